"""robovac-bringup: start the whole node graph for one run, supervise it, score it.

    robovac-bringup --world FILE --seed N --out DIR --clock lockstep|realtime [--single-process]

Parameters come from one YAML in Nav2's ``node: ros__parameters:`` layout (the
package's config/robovac.yaml, or --params); the run's own values (world, seed, clock,
output folder) are laid over it and the merged file is written to DIR/params.yaml,
which every node is started with. Process per node by default; --single-process runs
every node in this process on one executor.
"""
from __future__ import annotations

import argparse
import copy
import os
import sys
import time
from importlib import resources
from pathlib import Path

import yaml


# name -> (module, restartable). Order is start order: the world first.
NODES = {
    'world': ('robovac_sim.nodes.world_node', False),
    'sonar_driver': ('robovac_sim.nodes.sonar_driver', True),
    'imu_driver': ('robovac_sim.nodes.imu_driver', True),
    'wheel_encoder_driver': ('robovac_sim.nodes.wheel_encoder_driver', True),
    'cliff_driver': ('robovac_sim.nodes.cliff_driver', True),
    'evaluator': ('robovac_sim.nodes.evaluator', True),
    'ukf': ('robovac_localization.ukf_node', True),
    'occupancy_grid': ('robovac_mapping.occupancy_grid_node', True),
    'astar_planner': ('robovac_planning.astar_planner_node', True),
    'pid_controller': ('robovac_planning.pid_controller_node', True),
    'scripted_driver': ('robovac_sim.nodes.scripted_driver', True),
    'goal_sequencer': ('robovac_sim.nodes.goal_sequencer', True),
    'bag_recorder': ('robovac_bringup.bag_recorder', True),
}
DRIVERS = ('sonar_driver', 'imu_driver', 'wheel_encoder_driver', 'cliff_driver')
# What drives the wheels: the scripted test driver by default, or, with --goals, the
# planner and the controller sent to goals by the goal sequencer (both test fixtures
# stand in for the mission until it exists).
SCRIPTED = ('scripted_driver',)
MOTION = ('astar_planner', 'pid_controller', 'goal_sequencer')
CONTROLLERS = ('scripted_driver', 'pid_controller')    # answer every tick on /wheel_duty
FINAL_STATES = ('DONE', 'ERROR')


class BringupError(RuntimeError):
    """A bad argument or parameter file: said in one line, nothing started."""


def default_params_file() -> Path:
    return Path(str(resources.files('robovac_bringup') / 'config' / 'robovac.yaml'))


def default_world_file() -> Path:
    return Path(str(resources.files('robovac_bringup') / 'worlds' / 'living_room.yaml'))


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog='robovac-bringup', description=__doc__.split('\n')[0])
    ap.add_argument('--world', type=Path, default=None, help='world file (default: living_room)')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--out', type=Path, default=Path('out/run'), help='run folder')
    ap.add_argument('--clock', choices=('lockstep', 'realtime'), default='lockstep')
    ap.add_argument('--single-process', action='store_true',
                    help='all nodes in this process on one executor')
    ap.add_argument('--params', type=Path, default=None, help='parameter YAML to use')
    ap.add_argument('--nodes', default=None,
                    help=f'comma-separated subset of {",".join(NODES)}')
    ap.add_argument('--without', default='', help='comma-separated nodes to leave out')
    ap.add_argument('--max-sim-time', type=float, default=None,
                    help='end the run after this much sim time (s)')
    ap.add_argument('--timeout', type=float, default=None, help='end after this wall time (s)')
    ap.add_argument('--program', default=None,
                    help="scripted driver program, lines separated by ';'")
    ap.add_argument('--goals', default=None,
                    help="go-to-goal run: world-frame goals 'x,y;x,y;...' for the planner "
                         'and controller instead of the scripted driver')
    ap.add_argument('--goal-timeout', type=float, default=None,
                    help='sim s allowed per goal (with --goals)')
    ap.add_argument('--battery', type=float, default=None, help='initial state of charge 0..1')
    ap.add_argument('--no-record', action='store_true', help='do not record a bag')
    ap.add_argument('--gui', action='store_true', help='open the pybullet GUI')
    ap.add_argument('--quiet', action='store_true', help='no live status line')
    args = ap.parse_args(argv)
    if args.seed < 0:
        ap.error('--seed must be >= 0')
    return args


def select_nodes(args) -> list[str]:
    if args.nodes is None:
        left_out = SCRIPTED if args.goals is not None else MOTION
        names = [n for n in NODES if n not in left_out]
    else:
        names = [n.strip() for n in args.nodes.split(',') if n.strip()]
    without = {n.strip() for n in args.without.split(',') if n.strip()}
    if args.no_record:
        without.add('bag_recorder')
    unknown = sorted((set(names) | without) - set(NODES))
    if unknown:
        raise BringupError(f'unknown node(s) {unknown}; known: {", ".join(NODES)}')
    chosen = [n for n in NODES if n in names and n not in without]
    drivers = [n for n in chosen if n in CONTROLLERS]
    if len(drivers) > 1:
        raise BringupError(f'{" and ".join(drivers)} would both drive /wheel_duty; '
                           'choose one')
    return chosen


def load_params(path: Path) -> dict:
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        mark = getattr(err, 'problem_mark', None)      # one line, not PyYAML's excerpt
        why = (f'line {mark.line + 1}, column {mark.column + 1}: {err.problem}' if mark
               else ' '.join(str(err).split()))
        raise BringupError(f'{path}: cannot read parameters: {why}') from None
    if not isinstance(data, dict):
        raise BringupError(f'{path}: expected `node: ros__parameters: ...` mappings')
    for node, body in data.items():
        if not isinstance(body, dict) or set(body) != {'ros__parameters'} or \
                not isinstance(body['ros__parameters'], dict):
            raise BringupError(f'{path}: {node}: expected exactly one key ros__parameters '
                               'holding a mapping')
    return data


def run_params(args, nodes: list[str]) -> dict:
    """The parameter file's values with this run's own laid over them."""
    params = copy.deepcopy(load_params(args.params or default_params_file()))
    world = str((args.world or default_world_file()).resolve())

    def node(name):
        return params.setdefault(name, {'ros__parameters': {}})['ros__parameters']

    drivers = [d for d in DRIVERS if d in nodes]
    participants = drivers + (['evaluator'] if 'evaluator' in nodes else [])
    for name in nodes:
        p = node(name)
        p['use_sim_time'] = name != 'world'
        if name in DRIVERS or name in ('world', 'evaluator'):
            p['seed'] = args.seed
    w = node('world')
    stack = [n for n in nodes if n not in participants + ['world', 'bag_recorder']]
    w.update(world_file=world, clock_mode=args.clock, lockstep_participants=participants or [''],
             wait_for_nodes=stack or [''],
             wait_for_controller=any(n in nodes for n in CONTROLLERS), gui=bool(args.gui))
    if args.battery is not None:
        w['initial_battery_soc'] = float(args.battery)
    if args.max_sim_time:
        w['max_sim_time_s'] = float(args.max_sim_time)
    for d in drivers:
        node(d)['world_file'] = world          # each driver process builds a replica
    node('evaluator').update(world_file=world, output_dir=str(args.out.resolve()))
    if 'occupancy_grid' in nodes:
        mapping = node('occupancy_grid')
        mapping.setdefault('map_path', str(args.out.resolve() / 'map'))
        mapping['resume'] = True       # a restarted node picks its map up again
    if args.program is not None:
        node('scripted_driver')['program'] = [s.strip() for s in args.program.split(';')
                                              if s.strip()]
    if args.goals is not None:
        seq = node('goal_sequencer')
        seq['goals'] = [g.strip().replace(',', ' ') for g in args.goals.split(';') if g.strip()]
        seq['output_dir'] = str(args.out.resolve())
        if args.goal_timeout is not None:
            seq['goal_timeout_s'] = float(args.goal_timeout)
    node('bag_recorder')['output'] = str((args.out / 'bag').resolve())
    return {n: params[n] for n in nodes if n in params}


def child_env() -> dict:
    env = dict(os.environ)     # keeps the ROS wheels' LD_LIBRARY_PATH and bootstrap flag
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('FASTDDS_BUILTIN_TRANSPORTS', 'UDPv4')   # no /dev/shm segments to leak
    env.setdefault('PYTHONUNBUFFERED', '1')
    return env


class StatusLine:
    """One live line: sim time, real-time factor, state, battery."""

    def __init__(self, quiet: bool):
        self.quiet = quiet or not sys.stderr.isatty()
        self.last = 0.0

    def show(self, monitor, force=False) -> None:
        now = time.monotonic()
        if self.quiet and not force:
            return
        if not force and now - self.last < 0.5:
            return
        self.last = now
        battery = '--' if monitor.battery is None else f'{monitor.battery * 100:.0f}%'
        line = (f't={monitor.sim_time:7.1f} s  rtf={monitor.rtf():5.1f}  '
                f'state={monitor.state or "-":<18} battery={battery}')
        end = '\n' if force else '\r'
        sys.stderr.write('\x1b[2K' + line + end if not self.quiet else line + '\n')
        sys.stderr.flush()


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        nodes = select_nodes(args)
        if args.world is not None and not args.world.exists():
            raise BringupError(f'{args.world}: no such world file')
        args.out.mkdir(parents=True, exist_ok=True)
        for stem in ('map', 'map_coverage'):                  # an earlier run's maps
            for suffix in ('.yaml', '.pgm'):
                (args.out / f'{stem}{suffix}').unlink(missing_ok=True)
        params = run_params(args, nodes)
    except BringupError as err:
        print(f'robovac-bringup: {err}', file=sys.stderr)
        return 2
    params_file = args.out / 'params.yaml'
    params_file.write_text(yaml.safe_dump(params, sort_keys=False))
    from .monitor import run_processes, run_single_process  # rclpy only from here on
    runner = run_single_process if args.single_process else run_processes
    code = runner(args, nodes, params_file, child_env())
    _ensure_metrics(args)
    _render_map(args)
    if getattr(args, 'teardown_hung', False):   # a DDS entity that will not delete
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def _render_map(args) -> None:
    """map.png of the run: the saved map, the cleaned cells and both paths."""
    if not (args.out / 'map.yaml').exists():
        return
    from robovac_mapping.map_image import main as map_image
    try:
        map_image([str(args.out), '-o', str(args.out / 'map.png')])
    except SystemExit as err:          # a picture is not worth failing the run for
        if err.code not in (0, None):
            print(f'robovac-bringup: no map.png: {err}', file=sys.stderr)


def _ensure_metrics(args) -> None:
    """The evaluator writes metrics.json when it stops; score here if it could not, or
    if the mapping node saved its map after that."""
    if not (args.out / 'ground_truth.csv').exists():
        return
    metrics = args.out / 'metrics.json'
    inputs = [args.out / 'ground_truth.csv', args.out / 'map.yaml']
    newest = max(p.stat().st_mtime for p in inputs if p.exists())
    if metrics.exists() and metrics.stat().st_mtime >= newest:
        return
    from robovac_sim.run_record import evaluate_dir
    from robovac_sim.world_spec import load_world
    evaluate_dir(load_world(args.world or default_world_file()), args.out)


if __name__ == '__main__':
    sys.exit(main())
