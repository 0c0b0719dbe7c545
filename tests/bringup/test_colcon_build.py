"""colcon builds the five ament_python packages and the install tree works on its own.

One colcon build (module fixture) into a temporary build/install base, with the
venv's colcon; then checks the layout ROS expects (executables in lib/<pkg>, data in
share/<pkg>, the ament index markers) and runs executables from the install tree with
PYTHONPATH on the install tree's site-packages, never on src/. Skipped when colcon is
not installed in the venv.
"""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
VENV_BIN = Path(sys.executable).parent
COLCON = VENV_BIN / 'colcon'
PACKAGES = ('robovac_sim', 'robovac_localization', 'robovac_mapping', 'robovac_planning',
            'robovac_bringup')
SIM_EXECUTABLES = ('world', 'sonar_driver', 'imu_driver', 'wheel_encoder_driver',
                   'cliff_driver', 'evaluator', 'scripted_driver', 'robovac-evaluate')
PYVER = f'python{sys.version_info.major}.{sys.version_info.minor}'

pytestmark = pytest.mark.skipif(not COLCON.exists(), reason=f'no colcon in {VENV_BIN}')


def site_packages(install: Path, pkg: str) -> Path:
    return install / pkg / 'lib' / PYVER / 'site-packages'


def install_env(install: Path) -> dict:
    """An environment that sees robovac only through the install tree.

    The venv has the packages installed editable (a meta-path finder appended by a
    .pth file); entries on PYTHONPATH come first on sys.path, so the install tree wins.
    """
    env = dict(os.environ)
    for var in ('PYTHONDONTWRITEBYTECODE', 'PYTHONPYCACHEPREFIX', 'PYTHONHOME'):
        env.pop(var, None)
    paths = [str(site_packages(install, p)) for p in PACKAGES]
    env['PYTHONPATH'] = os.pathsep.join(paths)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(str(install / p) for p in PACKAGES)
    env['PATH'] = os.pathsep.join([str(VENV_BIN), env.get('PATH', '')])
    return env


@pytest.fixture(scope='module')
def install(tmp_path_factory):
    base = tmp_path_factory.mktemp('colcon')
    env = dict(os.environ)
    # The venv's python must be the one colcon runs setup.py with, and ament_package
    # (from the venv) must be importable by colcon-ros; no system ROS is needed.
    env['PATH'] = os.pathsep.join([str(VENV_BIN), env.get('PATH', '')])
    env['COLCON_HOME'] = str(base / 'colcon_home')      # no user defaults.yaml
    env.pop('COLCON_DEFAULTS_FILE', None)
    env['PYTHONDONTWRITEBYTECODE'] = '1'
    cmd = [str(COLCON), '--log-base', str(base / 'log'), 'build',
           '--base-paths', str(REPO / 'src'),
           '--build-base', str(base / 'build'), '--install-base', str(base / 'install'),
           '--event-handlers', 'console_direct-', 'console_cohesion-', 'status-',
           'summary+', 'console_stderr+']
    proc = subprocess.run(cmd, cwd=base, env=env, capture_output=True, text=True,
                          check=False, timeout=300)
    assert proc.returncode == 0, f'colcon build failed:\n{proc.stdout}\n{proc.stderr}'
    assert '5 packages finished' in proc.stdout, proc.stdout
    return base / 'install'


def test_every_package_is_installed(install):
    for pkg in PACKAGES:
        root = install / pkg
        assert (root / 'share' / pkg / 'package.xml').is_file(), pkg
        marker = root / 'share' / 'ament_index' / 'resource_index' / 'packages' / pkg
        assert marker.is_file(), marker
        assert (site_packages(install, pkg) / pkg / '__init__.py').is_file(), pkg
    assert (install / 'setup.sh').is_file()


def test_sim_executables_in_lib(install):
    lib = install / 'robovac_sim' / 'lib' / 'robovac_sim'
    for name in SIM_EXECUTABLES:
        exe = lib / name
        assert exe.is_file(), f'{exe} missing; have {sorted(p.name for p in lib.iterdir())}'
        assert os.access(exe, os.X_OK), exe


def test_bringup_files_installed(install):
    share = install / 'robovac_bringup' / 'share' / 'robovac_bringup'
    assert (share / 'package.xml').is_file()
    assert (share / 'config' / 'robovac.yaml').is_file()
    assert (share / 'worlds' / 'living_room.yaml').is_file()
    lib = install / 'robovac_bringup' / 'lib' / 'robovac_bringup'
    for name in ('robovac-bringup', 'bringup', 'bag_recorder', 'robovac-record',
                 'robovac-topic', 'robovac-bag'):
        assert os.access(lib / name, os.X_OK), name
    # package_data too: the bringup finds its defaults through importlib.resources.
    pkg = site_packages(install, 'robovac_bringup') / 'robovac_bringup'
    assert (pkg / 'config' / 'robovac.yaml').is_file()
    assert (pkg / 'worlds' / 'living_room.yaml').is_file()


def test_imports_come_from_install_tree(install):
    code = ('import ament_index_python as a, robovac_sim, robovac_sim.evaluation as e, '
            'robovac_bringup.bringup as b; '
            'print(robovac_sim.__file__); print(e.__file__); print(b.default_params_file()); '
            'print(a.get_package_share_directory("robovac_bringup"))')
    r = subprocess.run([sys.executable, '-c', code], env=install_env(install), cwd=install,
                       capture_output=True, text=True, check=False, timeout=60)
    assert r.returncode == 0, r.stderr
    sim_init, evaluation, params, share = r.stdout.split('\n')[:4]
    root = str(install.resolve())
    assert sim_init.startswith(root), sim_init
    assert evaluation.startswith(root), evaluation
    assert params.startswith(root) and Path(params).is_file(), params
    assert Path(share) == install / 'robovac_bringup' / 'share' / 'robovac_bringup', share


def write_straight_line(run_dir: Path, state: str) -> None:
    """ground_truth.csv: 3 s at 0.3 m/s along y = 2.0 from x = 1.0, vacuum on, 20 Hz."""
    run_dir.mkdir(parents=True, exist_ok=True)
    lines = ['t,x,y,yaw,vacuum,state']
    for i in range(61):
        t = i / 20.0
        lines.append(f'{t:.3f},{1.0 + 0.3 * t:.4f},2.0000,{0.0:.4f},1,{state}')
    (run_dir / 'ground_truth.csv').write_text('\n'.join(lines) + '\n')


# `state` as a number, and as the evaluator node's RunRecorder writes it (a word).
@pytest.mark.parametrize('state', ['1', 'CLEANING'], ids=['numeric-state', 'recorder-state'])
def test_installed_robovac_evaluate_scores_a_run_dir(install, tmp_path, state):
    lib = install / 'robovac_sim' / 'lib' / 'robovac_sim'
    world = install / 'robovac_bringup' / 'share' / 'robovac_bringup' / 'worlds' / \
        'living_room.yaml'
    run_dir = tmp_path / 'run'
    write_straight_line(run_dir, state)
    # A fresh bytecode cache shows which evaluation.py the executable really ran.
    pycache = tmp_path / 'pycache'
    env = dict(install_env(install), PYTHONPYCACHEPREFIX=str(pycache))
    r = subprocess.run([str(lib / 'robovac-evaluate'), '--world', str(world),
                        '--run-dir', str(run_dir)],
                       env=env, cwd=tmp_path, capture_output=True, text=True,
                       check=False, timeout=120)
    assert r.returncode == 0, f'robovac-evaluate failed:\n{r.stdout}\n{r.stderr}'
    metrics = json.loads((run_dir / 'metrics.json').read_text())
    assert metrics['coverage'] is not None and metrics['coverage'] > 0, metrics
    # A 0.9 m stroke of a brush well under 1 m wide cleans well under 1 m^2 of 20 m^2.
    assert metrics['coverage'] < 0.1, metrics
    assert math.isclose(metrics['sim_time_s'], 3.0, abs_tol=1e-6), metrics
    tag = f'cpython-{sys.version_info.major}{sys.version_info.minor}'
    compiled = sorted(str(p) for p in pycache.rglob(f'evaluation.{tag}.pyc'))
    installed = pycache / str(site_packages(install, 'robovac_sim').resolve()).lstrip('/') / \
        'robovac_sim' / f'evaluation.{tag}.pyc'
    assert compiled == [str(installed)], compiled
    assert not any(str(REPO / 'src').lstrip('/') in str(p) for p in pycache.rglob('*.pyc'))


def test_installed_robovac_bringup_error_path(install, tmp_path):
    exe = install / 'robovac_bringup' / 'lib' / 'robovac_bringup' / 'robovac-bringup'
    r = subprocess.run([str(exe), '--world', '/nonexistent', '--out', str(tmp_path / 'run')],
                       env=install_env(install), cwd=tmp_path, capture_output=True, text=True,
                       check=False, timeout=60)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert r.stderr.strip().splitlines() == ['robovac-bringup: /nonexistent: no such world file']
