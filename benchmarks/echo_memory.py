"""What the safety layer's echo memory would have done on recorded runs.

    .venv/bin/python benchmarks/echo_memory.py RUN_FOLDER [...] [NAME=VALUE ...]

RUN_FOLDERs are bench-motion runs or ``robovac-bringup --out`` folders (bag/,
ground_truth.csv, events.jsonl). Each bag's /sonar/* and /odometry/filtered are
replayed in bag order through ``safety.EchoMemory``, as the pid_controller feeds it,
and at every estimate the forward speed the memory allows is compared with what the
sonars' latest readings allow (``sonar_speed_limit``): where the memory's is lower,
the memory alone holds the robot. Per run it prints the seconds the memory alone held
it (below 0.02 m/s), how many of them with the robot's true rim more than 3 cm and
5 cm from every wall and obstacle (holds the world does not explain), and, for every
contact the evaluator logged, the memory's least limit over the 1.5 s before it.
NAME=VALUE overrides a SafetyConfig field (``echo_memory_s=1``).

Open loop: on a run recorded without the memory the robot did not answer it, so a
hold before a contact says the memory would have stopped the robot there, not what
it would have done next. Reads ground truth: a tool for the bench, not for the stack.
"""
from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np
import shapely
from lockstep_runs import bag_messages, read_ground_truth
from motion import WORLDS
from robovac_planning.safety import EchoMemory, SafetyConfig, points_speed_limit, sonar_speed_limit
from robovac_sim.evaluation import blocking_footprints
from robovac_sim.nodes.conversions import stamp_s, yaw_of
from robovac_sim.robot_geometry import ROBOT
from robovac_sim.world_spec import load_world, walls_geometry

HELD_M_S = 0.02
BEFORE_CONTACT_S = 1.5
SONARS = ('/sonar/left', '/sonar/center', '/sonar/right')


def world_of(folder: Path) -> str:
    name = folder.name.split('_goals')[0]
    if name not in WORLDS:
        raise SystemExit(f'{folder}: not a bench-motion run of a known world ({sorted(WORLDS)})')
    return name


def replay(folder: Path, config: SafetyConfig) -> tuple[np.ndarray, np.ndarray]:
    """Stamps of the estimates and the memory's own speed limit at each (inf where the
    current readings allow no more)."""
    memory = EchoMemory(config)
    latest: dict = {}
    stamps, limits = [], []
    for topic, _, msg in bag_messages(folder / 'bag', (*SONARS, '/odometry/filtered')):
        t = stamp_s(msg.header.stamp)
        if topic != '/odometry/filtered':
            name = topic.rsplit('/', 1)[1]
            memory.add(config.sonars[name], float(msg.range), t)
            latest[name] = (float(msg.range), t)
            continue
        p = msg.pose.pose
        memory.update_pose(p.position.x, p.position.y, yaw_of(p.orientation), t)
        own = points_speed_limit(memory.points_in_base(t),
                                 config.control_period_s + config.approach_time_s, config)
        now = min((sonar_speed_limit(config.sonars[n], r, t - ts, config)
                   for n, (r, ts) in latest.items()), default=math.inf)
        stamps.append(t)
        limits.append(own if own < now else math.inf)
    return np.array(stamps), np.array(limits)


def true_clearance(folder: Path, stamps: np.ndarray) -> np.ndarray:
    spec = load_world(WORLDS[world_of(folder)])
    gt = read_ground_truth(folder)
    x, y = np.interp(stamps, gt[:, 0], gt[:, 1]), np.interp(stamps, gt[:, 0], gt[:, 2])
    things = [walls_geometry(spec)]
    blocking = blocking_footprints(spec, ROBOT.height_m)
    if blocking is not None:
        things.append(blocking.boundary)
    return shapely.distance(shapely.union_all(things), shapely.points(x, y)) - ROBOT.radius_m


def contacts(folder: Path) -> list[float]:
    path = folder / 'events.jsonl'
    if not path.exists():
        return []
    events = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return [e['t'] for e in events if e['kind'] == 'collision']


def report(folder: Path, config: SafetyConfig) -> dict:
    t, limit = replay(folder, config)
    clear = true_clearance(folder, t)
    dt = np.diff(t, append=t[-1]) if len(t) else t
    held = limit < HELD_M_S
    out = {'run': str(folder), 'held_s': float(dt[held].sum()),
           'held_beyond_3cm_s': float(dt[held & (clear > 0.03)].sum()),
           'held_beyond_5cm_s': float(dt[held & (clear > 0.05)].sum()), 'contacts': []}
    for tc in contacts(folder):
        window = (t > tc - BEFORE_CONTACT_S) & (t <= tc)
        out['contacts'].append((tc, float(limit[window].min()) if window.any() else math.inf))
    return out


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    overrides, runs = {}, []
    fields = {f.name: f for f in dataclasses.fields(SafetyConfig)}
    for a in args:
        if '=' in a:
            name, text = a.split('=', 1)
            if name not in fields:
                raise SystemExit(f'{name!r} is not a field of SafetyConfig')
            kind = type(getattr(SafetyConfig(), name))
            overrides[name] = kind(float(text)) if kind is int else kind(text)
        else:
            runs.append(Path(a))
    if not runs:
        raise SystemExit(__doc__)
    config = dataclasses.replace(SafetyConfig(), **overrides)
    total = {'held_s': 0.0, 'held_beyond_3cm_s': 0.0, 'held_beyond_5cm_s': 0.0}
    n_contacts = n_held = 0
    for folder in runs:
        r = report(folder, config)
        for k in total:
            total[k] += r[k]
        print(f'{folder}: memory alone held {r["held_s"]:.1f} s, with the rim truly > 3 cm '
              f'clear {r["held_beyond_3cm_s"]:.1f} s, > 5 cm {r["held_beyond_5cm_s"]:.1f} s')
        for tc, least in r['contacts']:
            n_contacts += 1
            n_held += least < HELD_M_S
            print(f'    contact at {tc:.2f} s: least memory limit over the '
                  f'{BEFORE_CONTACT_S} s before it {least:.3f} m/s')
    print(f'{len(runs)} runs: held {total["held_s"]:.1f} s, {total["held_beyond_3cm_s"]:.1f} s '
          f'of it > 3 cm clear, {total["held_beyond_5cm_s"]:.1f} s > 5 cm; held before '
          f'{n_held} of {n_contacts} contacts')
    return 0


if __name__ == '__main__':
    sys.exit(main())
