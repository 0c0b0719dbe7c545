"""Pure tests of the bringup's argument, node-selection and parameter handling.

Nothing here calls rclpy.init or starts a node: parse_args, select_nodes, load_params
and run_params are plain functions, and the CLI's error path exits before rclpy is
imported (checked in a subprocess).
"""

import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from robovac_bringup.bringup import (
    DRIVERS,
    MOTION,
    NODES,
    BringupError,
    default_params_file,
    default_world_file,
    load_params,
    parse_args,
    run_params,
    select_nodes,
)

VENV_BIN = Path(sys.executable).parent


def bringup_cmd():
    exe = VENV_BIN / 'robovac-bringup'
    return [str(exe)] if exe.exists() else [sys.executable, '-m', 'robovac_bringup.bringup']


def run_cli(*argv, cwd=None):
    return subprocess.run([*bringup_cmd(), *argv], capture_output=True, text=True,
                          check=False, timeout=60, cwd=cwd)


# --- parse_args -----------------------------------------------------------------------


def test_parse_args_defaults():
    args = parse_args([])
    assert args.world is None
    assert args.seed == 0
    assert args.out == Path('out/run')
    assert args.clock == 'lockstep'
    assert args.single_process is False
    assert args.params is None
    assert args.nodes is None
    assert args.without == ''
    assert args.max_sim_time is None
    assert args.timeout is None
    assert args.program is None
    assert args.battery is None
    assert args.no_record is False
    assert args.gui is False
    assert args.quiet is False


def test_parse_args_values():
    args = parse_args(['--world', 'w.yaml', '--seed', '42', '--out', 'o', '--clock', 'realtime',
                       '--single-process', '--max-sim-time', '12.5', '--battery', '0.3',
                       '--no-record', '--quiet'])
    assert args.world == Path('w.yaml')
    assert args.seed == 42
    assert args.out == Path('o')
    assert args.clock == 'realtime'
    assert args.single_process is True
    assert args.max_sim_time == 12.5
    assert args.battery == 0.3
    assert args.no_record is True
    assert args.quiet is True


def test_parse_args_negative_seed_exits_2(capsys):
    with pytest.raises(SystemExit) as exc:
        parse_args(['--seed', '-1'])
    assert exc.value.code == 2
    assert '--seed must be >= 0' in capsys.readouterr().err


@pytest.mark.parametrize('argv', [['--clock', 'fast'], ['--clock'], ['--seed', 'x'],
                                  ['--bogus-flag']])
def test_parse_args_bad_values_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        parse_args(argv)
    assert exc.value.code == 2
    assert 'robovac-bringup' in capsys.readouterr().err


# --- select_nodes ---------------------------------------------------------------------


def test_select_nodes_default_is_all_but_the_motion_stack_in_start_order():
    nodes = select_nodes(parse_args([]))
    assert nodes == [n for n in NODES if n not in MOTION]
    assert nodes[0] == 'world'


def test_select_nodes_subset_keeps_start_order():
    nodes = select_nodes(parse_args(['--nodes', ' imu_driver , world,,evaluator ']))
    assert nodes == ['world', 'imu_driver', 'evaluator']


def test_select_nodes_without():
    nodes = select_nodes(parse_args(['--without', 'sonar_driver,bag_recorder']))
    assert 'sonar_driver' not in nodes and 'bag_recorder' not in nodes
    assert nodes == [n for n in NODES if n not in ('sonar_driver', 'bag_recorder', *MOTION)]


def test_select_nodes_no_record_drops_bag_recorder():
    nodes = select_nodes(parse_args(['--no-record']))
    assert nodes == [n for n in NODES if n != 'bag_recorder' and n not in MOTION]
    nodes = select_nodes(parse_args(['--nodes', 'world,bag_recorder', '--no-record']))
    assert nodes == ['world']


@pytest.mark.parametrize('argv, bad', [(['--nodes', 'world,lidar_driver'], 'lidar_driver'),
                                       (['--without', 'teleport'], 'teleport')])
def test_select_nodes_unknown_node_names_it(argv, bad):
    with pytest.raises(BringupError) as exc:
        select_nodes(parse_args(argv))
    assert bad in str(exc.value)


# --- load_params ----------------------------------------------------------------------


def test_load_params_package_config():
    params = load_params(default_params_file())
    assert set(NODES) <= set(params)
    for node, body in params.items():
        assert list(body) == ['ros__parameters'], node
        assert isinstance(body['ros__parameters'], dict), node
    assert params['world']['ros__parameters']['control_period_s'] == pytest.approx(0.05)


@pytest.mark.parametrize('text', [
    'world: [unclosed\n  ros__parameters: {a: 1\n',                  # malformed YAML
    'world:\n  ros__parameters:\n    a: 1\nimu_driver:\n  rate_hz: 20\n',  # no ros__parameters
    'world:\n  ros__parameters: [1, 2]\n',                            # parameters not a mapping
    'world:\n  ros__parameters: {a: 1}\n  extra: 2\n',                # a second key
    'world: 3\n',                                                     # node body not a mapping
    '- world\n- imu_driver\n',                                        # top level a list
    '',                                                               # empty file
    'just a string\n',                                                # top level a scalar
], ids=['malformed', 'no-ros-parameters', 'params-list', 'extra-key', 'body-scalar',
        'top-list', 'empty', 'top-scalar'])
def test_load_params_rejects_bad_file_naming_it(tmp_path, text):
    path = tmp_path / 'bad_params.yaml'
    path.write_text(text)
    with pytest.raises(BringupError) as exc:
        load_params(path)
    assert str(path) in str(exc.value)


def test_load_params_missing_file_names_it(tmp_path):
    path = tmp_path / 'nope.yaml'
    with pytest.raises(BringupError) as exc:
        load_params(path)
    assert str(path) in str(exc.value)


def test_load_params_node_without_ros_parameters_names_node(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('world:\n  ros__parameters: {}\ncliff_driver:\n  rate_hz: 20\n')
    with pytest.raises(BringupError) as exc:
        load_params(path)
    assert 'cliff_driver' in str(exc.value)


# --- run_params -----------------------------------------------------------------------


@pytest.fixture
def world_file(tmp_path):
    # A copy elsewhere, so that "the run's world" is distinguishable from the default.
    path = tmp_path / 'worlds' / 'my_room.yaml'
    path.parent.mkdir()
    path.write_text(default_world_file().read_text())
    return path


def test_run_params_lays_run_values_over_yaml(tmp_path, world_file, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = parse_args(['--world', str(world_file), '--seed', '7', '--clock', 'realtime',
                       '--out', 'runs/r1'])
    nodes = select_nodes(args)
    params = run_params(args, nodes)
    yaml_params = load_params(default_params_file())
    world = str(world_file.resolve())
    out = (tmp_path / 'runs' / 'r1').resolve()

    assert list(params) == nodes
    w = params['world']['ros__parameters']
    assert w['world_file'] == world
    assert w['seed'] == 7
    assert w['clock_mode'] == 'realtime'
    assert w['use_sim_time'] is False
    # The drivers and the evaluator acknowledge every tick.
    assert w['lockstep_participants'] == list(DRIVERS) + ['evaluator']
    assert w['wait_for_controller'] is True
    assert w['gui'] is False
    # The YAML's own values survive.
    for key, value in yaml_params['world']['ros__parameters'].items():
        assert w[key] == value, key

    for name in nodes:
        if name != 'world':
            assert params[name]['ros__parameters']['use_sim_time'] is True, name
    for d in DRIVERS:
        p = params[d]['ros__parameters']
        assert p['world_file'] == world
        assert p['seed'] == 7
        for key, value in yaml_params[d]['ros__parameters'].items():
            assert p[key] == value, (d, key)
    ev = params['evaluator']['ros__parameters']
    assert ev['output_dir'] == str(out)
    assert Path(ev['output_dir']).is_absolute()
    assert ev['world_file'] == world
    assert ev['seed'] == 7
    assert params['bag_recorder']['ros__parameters']['output'] == str(out / 'bag')
    assert params['bag_recorder']['ros__parameters']['exclude'] == ['^/sim/']
    # The YAML's own program when --program is not given.
    assert params['scripted_driver']['ros__parameters']['program'] == \
        yaml_params['scripted_driver']['ros__parameters']['program']
    # The merged parameters are a valid parameter file themselves.
    merged = tmp_path / 'params.yaml'
    merged.write_text(yaml.safe_dump(params, sort_keys=False))
    assert load_params(merged) == params


def test_run_params_default_world_and_lockstep(tmp_path):
    args = parse_args(['--out', str(tmp_path / 'o')])
    params = run_params(args, select_nodes(args))
    w = params['world']['ros__parameters']
    assert w['world_file'] == str(default_world_file().resolve())
    assert w['clock_mode'] == 'lockstep'
    assert w['seed'] == 0


def test_run_params_does_not_touch_defaults_between_runs(tmp_path):
    a = parse_args(['--seed', '1', '--out', str(tmp_path / 'a'), '--program', 'vacuum on'])
    run_params(a, select_nodes(a))
    b = parse_args(['--seed', '2', '--out', str(tmp_path / 'b')])
    pb = run_params(b, select_nodes(b))
    assert pb['world']['ros__parameters']['seed'] == 2
    assert pb['scripted_driver']['ros__parameters']['program'] != ['vacuum on']


def test_run_params_subset_of_drivers(tmp_path):
    args = parse_args(['--nodes', 'world,cliff_driver,imu_driver,evaluator',
                       '--out', str(tmp_path / 'o')])
    nodes = select_nodes(args)
    params = run_params(args, nodes)
    assert set(params) == {'world', 'imu_driver', 'cliff_driver', 'evaluator'}
    w = params['world']['ros__parameters']
    assert w['lockstep_participants'] == ['imu_driver', 'cliff_driver', 'evaluator']
    # No scripted driver: the world must not wait for a controller that never comes.
    assert w['wait_for_controller'] is False
    assert 'world_file' in params['imu_driver']['ros__parameters']
    assert 'sonar_driver' not in params


def test_run_params_without_scripted_driver(tmp_path):
    args = parse_args(['--without', 'scripted_driver', '--out', str(tmp_path / 'o')])
    params = run_params(args, select_nodes(args))
    assert 'scripted_driver' not in params
    assert params['world']['ros__parameters']['wait_for_controller'] is False
    assert params['world']['ros__parameters']['lockstep_participants'] == \
        list(DRIVERS) + ['evaluator']


def test_run_params_wait_for_controller_overridden_even_if_yaml_says_true(tmp_path):
    p = load_params(default_params_file())
    p['world']['ros__parameters']['wait_for_controller'] = True
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump(p))
    args = parse_args(['--params', str(path), '--nodes', 'world,imu_driver',
                       '--out', str(tmp_path / 'o')])
    params = run_params(args, select_nodes(args))
    assert params['world']['ros__parameters']['wait_for_controller'] is False


def test_run_params_program_splits_on_semicolon(tmp_path):
    args = parse_args(['--program', ' vacuum on;goto 1.0 2.0 ;; wait 3;vacuum off; ',
                       '--out', str(tmp_path / 'o')])
    params = run_params(args, select_nodes(args))
    assert params['scripted_driver']['ros__parameters']['program'] == \
        ['vacuum on', 'goto 1.0 2.0', 'wait 3', 'vacuum off']


def test_run_params_battery_and_sim_time(tmp_path):
    args = parse_args(['--battery', '0.25', '--max-sim-time', '30', '--out', str(tmp_path)])
    w = run_params(args, select_nodes(args))['world']['ros__parameters']
    assert w['initial_battery_soc'] == 0.25
    assert w['max_sim_time_s'] == 30.0


def test_run_params_custom_params_file(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('world:\n  ros__parameters:\n    physics_rate_hz: 120.0\n'
                    'imu_driver:\n  ros__parameters:\n    rate_hz: 50.0\n')
    args = parse_args(['--params', str(path), '--nodes', 'world,imu_driver,sonar_driver',
                       '--out', str(tmp_path / 'o')])
    params = run_params(args, select_nodes(args))
    assert params['world']['ros__parameters']['physics_rate_hz'] == 120.0
    assert params['imu_driver']['ros__parameters']['rate_hz'] == 50.0
    # A selected node missing from the file still gets the run's values.
    sonar = params['sonar_driver']['ros__parameters']
    assert sonar['use_sim_time'] is True and 'world_file' in sonar


def test_run_params_bad_params_file_is_bringup_error(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('world: {}\n')
    args = parse_args(['--params', str(path), '--out', str(tmp_path / 'o')])
    with pytest.raises(BringupError) as exc:
        run_params(args, select_nodes(args))
    assert str(path) in str(exc.value)


# --- the package's files --------------------------------------------------------------


def test_default_files_exist_and_world_loads():
    from robovac_sim.world_spec import load_world
    assert default_params_file().is_file()
    assert default_world_file().is_file()
    assert default_params_file().name == 'robovac.yaml'
    spec = load_world(default_world_file())
    assert spec.name == 'living_room'


# --- the CLI's error path -------------------------------------------------------------


def test_cli_nonexistent_world_exits_2_with_one_line(tmp_path):
    out = tmp_path / 'run'
    r = run_cli('--world', '/nonexistent', '--out', str(out))
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith('robovac-bringup: ')
    assert '/nonexistent' in lines[0]
    assert 'Traceback' not in r.stderr
    assert not out.exists()          # nothing started, nothing written


def test_cli_unknown_node_exits_2_with_one_line(tmp_path):
    r = run_cli('--nodes', 'world,warp_drive', '--out', str(tmp_path / 'run'))
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and 'warp_drive' in lines[0], r.stderr


def test_cli_malformed_params_exits_2_with_one_line(tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text('world: [unclosed\n  ros__parameters: {a: 1\n')
    r = run_cli('--params', str(path), '--out', str(tmp_path / 'run'))
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0], r.stderr


def test_cli_negative_seed_exits_2(tmp_path):
    r = run_cli('--seed', '-3', '--out', str(tmp_path / 'run'))
    assert r.returncode == 2
    assert '--seed must be >= 0' in r.stderr


def test_bringup_module_does_not_import_rclpy():
    code = ('import sys, robovac_bringup.bringup as b; '
            'b.run_params(b.parse_args(["--out", "/tmp/x"]), list(b.NODES)); '
            'print("rclpy" in sys.modules)')
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                       check=False, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == 'False'



def test_default_graph_is_driven_by_the_scripted_driver_alone():
    nodes = select_nodes(parse_args([]))
    assert 'scripted_driver' in nodes
    assert not {'astar_planner', 'pid_controller', 'goal_sequencer'} & set(nodes)


def test_goals_swap_the_scripted_driver_for_planner_controller_and_sequencer(tmp_path):
    args = parse_args(['--goals', '1.5,2.0; 3,1', '--goal-timeout', '60',
                       '--out', str(tmp_path / 'o')])
    nodes = select_nodes(args)
    assert 'scripted_driver' not in nodes
    assert {'astar_planner', 'pid_controller', 'goal_sequencer', 'ukf',
            'occupancy_grid'} <= set(nodes)
    params = run_params(args, nodes)
    seq = params['goal_sequencer']['ros__parameters']
    assert seq['goals'] == ['1.5 2.0', '3 1']
    assert seq['goal_timeout_s'] == 60.0
    assert seq['output_dir'] == str((tmp_path / 'o').resolve())
    w = params['world']['ros__parameters']
    assert w['wait_for_controller'] is True          # the controller answers every tick
    assert {'astar_planner', 'pid_controller', 'goal_sequencer'} <= set(w['wait_for_nodes'])


def test_two_nodes_driving_the_wheels_is_an_error():
    args = parse_args(['--nodes', 'world,scripted_driver,pid_controller'])
    with pytest.raises(BringupError, match='both drive /wheel_duty'):
        select_nodes(args)
