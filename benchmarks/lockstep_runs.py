"""Scripted lockstep missions of robovac-bringup, shared by the benchmarks.

A mission is one run of the whole node graph (process per node, lockstep clock, bag
recorded) with the scripted test driver playing a program, in one world with one
seed. Before anything runs the planned centre path is checked against every wall,
obstacle and hole with shapely; runs go at most ``PARALLEL_RUNS`` at a time, each in
its own ROS domain, into <out>/runs/<mission name>. A benchmark then scores each run
folder (``simulate_and_score``) and writes plain JSON (``jsonable``).

Worlds are passed as a mapping of world name -> world file, so each benchmark keeps
its own set.
"""
from __future__ import annotations

import argparse
import fcntl
import itertools
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import shapely
from robovac_sim.evaluation import to_frame
from robovac_sim.robot_geometry import ROBOT
from robovac_sim.world_spec import load_world, obstacle_footprint, walls_geometry
from shapely.geometry import LineString, Point, Polygon

REPO = Path(__file__).resolve().parents[1]
FLOORPLANS = REPO.parent / 'shared' / 'floorplans'
MIN_CLEARANCE_M = 0.3           # planned centre path to any wall, obstacle or hole
PARALLEL_RUNS = 2               # a 2-core machine
DOMAIN_IDS = range(215, 233)    # ROS domains clear of the tests' random 100-200


@dataclass(frozen=True)
class Mission:
    world: str
    kind: str                   # what the program does, e.g. straight | turns | loop
    seed: int
    commands: tuple             # scripted driver program lines
    path: tuple                 # planned centre path (start pose first), for the check
    max_sim_time_s: float
    goals: tuple = ()           # go-to-goal run (world-frame points) instead of commands
    goal_timeout_s: float = 0.0

    @property
    def name(self) -> str:
        return f'{self.world}_{self.kind}_s{self.seed}'

    @property
    def program(self) -> str:
        return '; '.join(self.commands)

    def driver_args(self) -> list[str]:
        """What drives the robot: the scripted program, or the stack sent to goals."""
        if self.goals:
            return ['--goals', ';'.join(f'{x:g},{y:g}' for x, y in self.goals),
                    '--goal-timeout', f'{self.goal_timeout_s:g}']
        return ['--program', self.program]


def gotos(points) -> list[str]:
    return [f'goto {x:g} {y:g}' for x, y in points]


# ----------------------------------------------------------------------- clearance


def hazards(spec):
    """Everything the robot's centre must keep away from: walls, solid obstacles, holes."""
    parts = [walls_geometry(spec)]
    parts += [obstacle_footprint(o) for o in spec.obstacles
              if getattr(o, 'z_min', 0.0) < ROBOT.height_m]
    parts += [Polygon(h.polygon) for h in spec.holes]
    return shapely.union_all(parts)


def planned_clearance(mission: Mission, world_file) -> float:
    """Smallest distance of the planned path to a hazard; the dock itself is exempt (it
    sits 0.2 m from its wall), so the first leg is checked from 0.15 m out."""
    spec = load_world(world_file)
    hz = hazards(spec)
    path = list(mission.path)
    first = LineString(path[:2])
    if first.length > 0.15:
        path[0] = first.interpolate(0.15).coords[0]
    legs = [LineString([a, b]) for a, b in itertools.pairwise(path) if a != b]
    return min([leg.distance(hz) for leg in legs] + [Point(path[-1]).distance(hz)])


def check_planned(missions: list[Mission], worlds: dict) -> bool:
    """Print why a mission's planned path comes too near a hazard; True if none does."""
    for m in missions:
        clearance = planned_clearance(m, worlds[m.world])
        if clearance < MIN_CLEARANCE_M:
            print(f'{m.name}: planned path comes {clearance:.3f} m from a hazard '
                  f'(< {MIN_CLEARANCE_M} m)', file=sys.stderr)
            return False
    print(f'{len(missions)} missions, planned paths >= {MIN_CLEARANCE_M} m from hazards')
    return True


def driven_clearance(world_gt: np.ndarray, world_file) -> float:
    """Smallest distance of the robot's centre to a hazard over the run (ground truth,
    every 5th tick), once it is 0.15 m away from the dock it starts on."""
    spec = load_world(world_file)
    xy = world_gt[::5, 1:3]
    away = np.hypot(*(xy - np.array(spec.start_pose[:2])).T) > 0.15
    if not away.any():
        return math.nan
    return float(shapely.distance(shapely.points(xy[away]), hazards(spec)).min())


# ----------------------------------------------------------------------- running


def run_dir(out: Path, mission: Mission) -> Path:
    return out / 'runs' / mission.name


def bringup_argv(mission: Mission, folder: Path, world_file) -> list[str]:
    return [sys.executable, '-m', 'robovac_bringup.bringup', '--world', str(world_file),
            '--seed', str(mission.seed), '--out', str(folder), '--clock', 'lockstep',
            '--max-sim-time', f'{mission.max_sim_time_s:g}', *mission.driver_args(), '--quiet']


def run_env(domain: int) -> dict:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               FASTDDS_BUILTIN_TRANSPORTS='UDPv4', PYTHONUNBUFFERED='1')
    return env


def start_run(mission: Mission, out: Path, domain: int, world_file) -> tuple:
    folder = run_dir(out, mission)
    if folder.exists():
        subprocess.run(['rm', '-rf', str(folder)], check=True)
    folder.mkdir(parents=True)
    log = open(folder / 'bringup.log', 'wb')    # noqa: SIM115 (open while it runs)
    proc = subprocess.Popen(bringup_argv(mission, folder, world_file), env=run_env(domain),
                            stdout=log, stderr=subprocess.STDOUT)
    return proc, log, time.monotonic()


def wall_limit(mission: Mission) -> float:
    return 120.0 + mission.max_sim_time_s        # RTF >= 1 even with two runs at once


def claim_domains(n: int) -> tuple[list[int], list]:
    """n ROS domains of DOMAIN_IDS no other benchmark on this machine holds, each held
    by an exclusive lock on a file in the temp directory until the returned files are
    closed (or the process ends). Two benchmarks run at once once picked their domains
    from their pids and shared one: each run then heard the other's graph (a
    localization run ended when the other's mission said DONE)."""
    base = os.getpid() % len(DOMAIN_IDS)
    domains, locks = [], []
    for i in range(len(DOMAIN_IDS)):
        domain = DOMAIN_IDS[(base + i) % len(DOMAIN_IDS)]
        lock = open(Path(tempfile.gettempdir()) / f'robovac-bench-domain-{domain}.lock', 'w')  # noqa: SIM115
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        domains.append(domain)
        locks.append(lock)
        if len(domains) == n:
            return domains, locks
    for lock in locks:
        lock.close()
    raise SystemExit(f'no free ROS domain in {DOMAIN_IDS.start}-{DOMAIN_IDS.stop - 1}: '
                     'too many benchmarks at once')


def run_all(missions: list[Mission], out: Path, worlds: dict) -> dict[str, float]:
    """Run the missions, PARALLEL_RUNS at a time; returns each run's wall time (s)."""
    domains, locks = claim_domains(PARALLEL_RUNS)
    try:
        return _run_on(domains, missions, out, worlds)
    finally:
        for lock in locks:
            lock.close()


def _run_on(domains: list[int], missions: list[Mission], out: Path,
            worlds: dict) -> dict[str, float]:
    pending = list(missions)
    running: dict[int, tuple] = {}               # domain -> (mission, proc, log, t0)
    walls: dict[str, float] = {}
    while pending or running:
        for domain in domains:
            if domain not in running and pending:
                mission = pending.pop(0)
                running[domain] = (mission, *start_run(mission, out, domain,
                                                       worlds[mission.world]))
                print(f'  start {mission.name} (domain {domain})', flush=True)
        time.sleep(0.5)
        for domain, (mission, proc, log, t0) in list(running.items()):
            elapsed = time.monotonic() - t0
            if proc.poll() is None and elapsed > wall_limit(mission):
                print(f'  {mission.name}: over {wall_limit(mission):.0f} s wall, stopping',
                      flush=True)
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            if proc.poll() is not None:
                log.close()
                walls[mission.name] = elapsed
                print(f'  done  {mission.name}: exit {proc.returncode}, {elapsed:.0f} s wall',
                      flush=True)
                del running[domain]
    return walls


def simulate_and_score(missions: list[Mission], worlds: dict, out: Path, replay_only: bool,
                       score_run) -> tuple:
    """Run the missions (unless ``replay_only``), then ``score_run(mission, folder)`` ->
    list of records for each. Returns records, the runs that could not be scored, each
    run's wall time, and the wall time of simulating and of scoring (s)."""
    t0 = time.monotonic()
    walls = {} if replay_only else run_all(missions, out, worlds)
    sim_wall = time.monotonic() - t0

    t1 = time.monotonic()
    records, failed = [], []
    for m in missions:
        folder = run_dir(out, m)
        try:
            records += score_run(m, folder)
        except (OSError, ValueError, KeyError, IndexError) as err:
            failed.append(m.name)
            print(f'{m.name}: cannot score: {err}', file=sys.stderr)
    return records, failed, walls, sim_wall, time.monotonic() - t1


# ----------------------------------------------------------------------- recorded data


def bag_messages(bag: Path, topics):
    """(topic, bag time ns, message) of the bag's messages on ``topics``, in bag-time
    order (rosbags only, no ROS)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        for conn, t_ns, raw in reader.messages(connections=conns):
            yield conn.topic, t_ns, reader.deserialize(raw, conn.msgtype)


def grid_of(msg):
    """(occupancy, geometry) of a bagged nav_msgs/OccupancyGrid: the values as an int16
    (height, width) array and the planner's GridGeometry of its cells."""
    from robovac_planning.config_space import GridGeometry
    info = msg.info
    occupancy = np.array(msg.data, dtype=np.int16).reshape(info.height, info.width)
    return occupancy, GridGeometry(info.resolution, info.origin.position.x,
                                   info.origin.position.y)


def read_ground_truth(folder: Path) -> np.ndarray:
    """Rows t, x, y, yaw of ground_truth.csv (world frame)."""
    return np.atleast_2d(np.loadtxt(folder / 'ground_truth.csv', delimiter=',', skiprows=1,
                                    usecols=(0, 1, 2, 3)))


def to_odom(gt: np.ndarray) -> np.ndarray:
    """Ground truth in the odom frame, whose origin is the first ground-truth pose."""
    origin = tuple(gt[0, 1:4])
    x, y = to_frame(gt[:, 1], gt[:, 2], origin)
    return np.column_stack([gt[:, 0], x, y, np.unwrap(gt[:, 3]) - origin[2]])


def from_odom(x: float, y: float, origin) -> tuple[float, float]:
    """A point of the odom frame in the world frame: ``to_odom``'s inverse for the odom
    frame whose origin sits at world pose ``origin`` (x, y, yaw)."""
    c, s = math.cos(origin[2]), math.sin(origin[2])
    return origin[0] + c * x - s * y, origin[1] + s * x + c * y


# ----------------------------------------------------------------------- CLI and output


def bench_args(doc: str, default_out: Path, quick_help: str, argv=None, worlds=()):
    """The benchmarks' common command line: --quick, --out, --replay-only, and with
    ``worlds`` given, --world to run only some of them (repeatable)."""
    ap = argparse.ArgumentParser(description=doc.split('\n')[0])
    ap.add_argument('--quick', action='store_true', help=quick_help)
    if worlds:
        ap.add_argument('--world', action='append', choices=sorted(worlds),
                        help='run only this world (repeatable; default: all)')
    ap.add_argument('--out', type=Path, default=default_out)
    ap.add_argument('--replay-only', action='store_true',
                    help='score the run folders already in --out; simulate nothing')
    return ap.parse_args(argv)


def fmt(value, spec) -> str:
    return '-' if value is None else format(value, spec)


def jsonable(value):
    """Plain JSON: infinities (a diverged filter) become null."""
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_results(out: Path, quick: bool, missions: list[Mission], records: list[dict],
                  summary: dict, cost: dict, **extra) -> Path:
    """<out>/results.json: the missions, one record per run and estimator or model, the
    summary and the cost table (plus ``extra`` top-level entries)."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / 'results.json'
    path.write_text(json.dumps(jsonable(
        {'quick': quick, 'missions': [asdict(m) for m in missions], **extra,
         'records': records, 'summary': summary, 'cost': cost}), indent=2))
    return path
