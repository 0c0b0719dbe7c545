"""How well the controller's jamb fix (crossing.JambFix) would have measured the
estimate's lateral drift in recorded crossings of bench-motion's passage.

    .venv/bin/python benchmarks/jamb_fix.py RUN_FOLDER [...] [--mapped | --planned]
                                                    [half_width=0.20]
                                                    [NAME=VALUE ...]

RUN_FOLDERs are bench-motion runs of motion_passages (bag/, ground_truth.csv,
estimate.csv). The passage's true throat (the inner wall's gap, x 2.95-3.05 m,
y 1.20-1.63 m of the world) is put into the odom frame with the run's first
ground-truth pose, its axis the way the estimate faces (east or west); each bag's
/sonar/left and /sonar/right readings are fed to a JambFix with the estimate's pose
at their stamp, as the pid_controller feeds it. ``half_width`` is the throat's half
width the fix is given (the map's 0.40 m gap: 0.20; the world's is 0.215).
``--mapped``: the fix gets a throat of the map: ``find_throats`` on the
bag's latest /map along a line through the passage's middle (none where the map has
no throat there), so the map's errors (a gap narrowed by the arcs, a jamb smeared
along the axis) are in play. ``--planned``: the throat the controller had, the first
``find_throats`` finds along each /plan on the configuration space of the latest /map
before it (``MotionController._approach``), so a probe path's crossing off the gap's
line and the map of the moment are in play too. NAME=VALUE overrides a CrossingConfig
field.

The fix is right when the controller, steering the corrected pose onto the throat's
axis, puts the robot on the true passage's axis: when it equals the estimate's offset
from the fix's throat less the truth's offset from the true axis (with the true throat:
the estimate's lateral error). Prints, over the crossings (the robot's true centre
passing the wall's middle), how many had a fix by the time the estimate was 0.12 m
before the middle, and for every reading where a fix applied, the fix against that:
the share within 1 and 2 cm, the share more than 3 cm off with and without the fix,
and the mean error left with and without it. Open loop: the robot did not answer the
fix, so where it came in at an angle the fix may find nothing. Reads ground truth: a
tool for the bench, not for the stack.
"""
from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
from lockstep_runs import bag_messages, grid_of, read_ground_truth, to_odom
from robovac_planning.crossing import CrossingConfig, JambFix, axis_frame, first_throat
from robovac_planning.config_space import CSpaceConfig, inflate
from robovac_planning.path_smoothing import THROAT_SLACK_M, Throat, find_throats
from robovac_planning.safety import SafetyConfig
from robovac_sim.evaluation import to_frame

MIDDLE_WORLD = (3.0, 1.415)         # benchmarks/worlds/motion_passages.yaml's passage


def parse(args):
    runs, half, over, mapped = [], 0.20, {}, False
    fields = {f.name: f for f in dataclasses.fields(CrossingConfig)}
    for a in args:
        name, sep, value = a.partition('=')
        if a in ('--mapped', '--planned'):
            mapped = a[2:]
        elif not sep:
            runs.append(Path(a))
        elif name == 'half_width':
            half = float(value)
        elif name in fields:
            kind = type(getattr(CrossingConfig(), name))
            over[name] = (value.lower() == 'true') if kind is bool else kind(float(value))
        else:
            raise SystemExit(f'{name!r} is neither half_width nor a CrossingConfig field')
    return runs, half, CrossingConfig(**over), mapped


def mapped_throats(grid, middle, east) -> dict:
    """The throat find_throats finds on the /map ``grid`` along a line through the
    passage's middle, each way (+1 east, -1 west; None where the map has none there)."""
    occupancy, geometry = grid_of(grid)
    occupied = occupancy >= CSpaceConfig().occupied_threshold
    reach = CSpaceConfig().inflation_radius_m + THROAT_SLACK_M
    out = {}
    for side in (+1, -1):
        line = np.array([middle - 0.8 * side * east, middle + 0.8 * side * east])
        _, found = find_throats(line, occupied, geometry, reach)
        near = [t for t in found if math.dist(t.centre, middle) < 0.12]
        out[side] = near[0] if near else None
    return out


def planned_throat(plan, grid):
    """The first throat along the /plan ``plan`` on the configuration space of the
    /map ``grid`` (None: none, or no map yet): crossing.first_throat, as the
    controller's _approach takes it."""
    if grid is None or len(plan.poses) < 2:
        return None
    cspace = inflate(*grid_of(grid), CSpaceConfig())
    points = np.array([(p.pose.position.x, p.pose.position.y) for p in plan.poses])
    return first_throat(points, cspace)


def replay(run: Path, half: float, config: CrossingConfig, mapped=False):
    """(fix rows (fix, right fix), crossings, crossings with a fix) of one run."""
    gtw = read_ground_truth(run)
    origin = tuple(gtw[0, 1:4])
    gt = to_odom(gtw)
    est = np.loadtxt(run / 'estimate.csv', delimiter=',', skiprows=1, ndmin=2)
    cx, cy = to_frame(np.array([MIDDLE_WORLD[0]]), np.array([MIDDLE_WORLD[1]]), origin)
    middle = np.array([float(cx[0]), float(cy[0])])
    east = np.array([math.cos(-origin[2]), math.sin(-origin[2])])
    true = {+1: Throat(tuple(middle), tuple(east), half, (0, 0)),
            -1: Throat(tuple(middle), tuple(-east), half, (0, 0))}
    given = dict(true) if not mapped else {+1: None, -1: None}
    latest_map = None
    safety = SafetyConfig()
    fix = JambFix(config, safety.sonars['left'], safety.sonars['right'],
                  safety.robot_radius_m)
    rows, fixed_before = [], []
    topics = ['/sonar/left', '/sonar/right'] + (['/map', '/plan'] if mapped else [])
    for topic, _, msg in bag_messages(run / 'bag', topics):
        if topic == '/map':
            latest_map = msg
            if mapped == 'mapped':
                given = mapped_throats(msg, middle, east)
            continue
        if topic == '/plan':
            if mapped == 'planned':
                throat = planned_throat(msg, latest_map)
                given = {+1: throat, -1: throat}
            continue
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        j, i = np.searchsorted(est[:, 0], t), np.searchsorted(gt[:, 0], t)
        if j >= len(est) or i >= len(gt):
            continue
        pose = tuple(est[j, 1:4])
        side = +1 if math.cos(pose[2] - math.atan2(east[1], east[0])) >= 0 else -1
        throat = given[side]
        if mapped == 'planned' and throat is not None:
            if math.dist(throat.centre, middle) > 0.15:
                throat = None               # a throat of the path, not the passage
            else:                           # the true throat the way the plan goes
                side = +1 if float(np.dot(throat.axis, east)) >= 0 else -1
        fix.set_throat(throat)
        if throat is None:
            continue
        fix.corrected(pose)                 # as the controller's cycle: forgets far away
        fix.add_range(topic.rsplit('/', 1)[-1], msg.range, t, pose)
        e = fix.fix(pose)
        along = axis_frame(true[side], *pose)[0]
        right = axis_frame(throat, *pose)[1] - axis_frame(true[side], *gt[i, 1:4])[1]
        if e != 0.0:
            rows.append((e, right))
        if -0.2 <= along <= -0.12:
            fixed_before.append((t, e != 0.0))
    # crossings: the true centre passing the middle along the axis
    a = np.array([axis_frame(true[+1], *p)[:2] for p in gt[:, 1:4]])
    passes = np.flatnonzero((np.diff(np.sign(a[:, 0])) != 0) & (np.abs(a[1:, 1]) < 0.1))
    crossings, with_fix = 0, 0
    for k in passes:
        crossings += 1
        t = gt[k, 0]
        window = [f for tt, f in fixed_before if t - 4.0 <= tt <= t]
        with_fix += any(window)
    return rows, crossings, with_fix


def main(argv=None) -> int:
    runs, half, config, mapped = parse(sys.argv[1:] if argv is None else argv)
    if not runs:
        raise SystemExit(__doc__)
    all_rows, n_cross, n_fix = [], 0, 0
    for run in runs:
        rows, crossings, with_fix = replay(run, half, config, mapped)
        all_rows += rows
        n_cross += crossings
        n_fix += with_fix
        r = np.array(rows) if rows else np.zeros((0, 2))
        err = np.abs(r[:, 0] - r[:, 1]) if len(r) else r
        median = np.median(err) * 100 if len(r) else math.nan
        print(f'{run}: crossings {crossings}, with a fix {with_fix}; readings fixed '
              f'{len(r)}, median |fix - right| {median:.2f} cm')
    r = np.array(all_rows) if all_rows else np.zeros((0, 2))
    given = {'mapped': "the map's throat", 'planned': "the plan's throat"}.get(
        mapped, f'half_width {half} m')
    print(f'\n{n_fix} of {n_cross} crossings had a fix 0.12-0.2 m before the middle '
          f'({given})')
    if len(r):
        err = np.abs(r[:, 0] - r[:, 1])
        unfixed = np.abs(r[:, 1])
        print(f'{len(r)} readings with a fix: within 1 cm {np.mean(err <= 0.01):.2f}, within '
              f'2 cm {np.mean(err <= 0.02):.2f}; mean lateral error {np.mean(unfixed) * 100:.2f} '
              f'cm without the fix, {np.mean(err) * 100:.2f} cm with it; more than 3 cm off '
              f'{np.mean(err > 0.03):.3f} with it, {np.mean(unfixed > 0.03):.3f} without')
    return 0


if __name__ == '__main__':
    sys.exit(main())
