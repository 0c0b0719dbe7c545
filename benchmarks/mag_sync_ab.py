"""A/B of the ukf node's MeasurementSync on recorded runs: mag_wait_s 0 (the magnetometer
never waited for, as before) against the default (waited for while live).

    .venv/bin/python benchmarks/mag_sync_ab.py RUN_DIR [RUN_DIR ...]

The node receives /imu/data, /imu/mag and /joint_states in arrival order; the bag keeps
that order (as the recorder received them), so each run's messages are pushed in bag
order through MeasurementSync, the released samples fed to the double UKF, and the
estimate scored against ground truth (ATE RMSE, as benchmarks/localization.py). The
localization benchmark itself groups readings by stamp and so never loses one.
"""
from __future__ import annotations

import sys
from pathlib import Path

from localization import replay, score
from lockstep_runs import bag_messages, read_ground_truth, to_odom
from robovac_localization.conversions import (
    imu_sample,
    mag_sample,
    stamp_s,
    wheel_sample,
)
from robovac_localization.localizer import MeasurementSync

TOPICS = ('/imu/data', '/imu/mag', '/joint_states')


def samples_in_arrival_order(bag: Path, mag_wait_s: float):
    """The samples MeasurementSync releases when fed the bag in its order, converted as
    the ukf node converts them; and its count of stale readings."""
    sync, out = MeasurementSync(mag_wait_s=mag_wait_s), []
    convert = {'/imu/data': ('imu', imu_sample), '/imu/mag': ('mag', mag_sample),
               '/joint_states': ('wheels', wheel_sample)}
    for topic, _, msg in bag_messages(bag, TOPICS):
        stream, to_sample = convert[topic]
        value = to_sample(msg)
        if value is not None:
            sync.push(stream, stamp_s(msg.header.stamp), value)
        out += sync.pop()
    return out, sync.stale


def main(argv) -> int:
    if not argv:
        print(__doc__, file=sys.stderr)
        return 2
    default = MeasurementSync().mag_wait_s
    print(f'{"run":32} {"mag_wait_s 0: stale, kept, ATE m":>34} '
          f'{f"mag_wait_s {default}: stale, kept, ATE m":>36}')
    totals = {0.0: [], default: []}
    for folder in map(Path, argv):
        gt = to_odom(read_ground_truth(folder))
        cols = []
        for wait, ates in totals.items():
            samples, stale = samples_in_arrival_order(folder / 'bag', wait)
            estimate, _, _ = replay(samples, 'double')
            ate = score(estimate, gt)['ate_rmse_m']
            ates.append(ate)
            cols.append(f'{stale:6d} {sum(s.mag is not None for s in samples):7d} {ate:8.3f}')
        print(f'{folder.name:32} {cols[0]:>34} {cols[1]:>36}')
    print('mean ATE m: ' + ', '.join(f'mag_wait_s {w}: {sum(v) / len(v):.4f}'
                                     for w, v in totals.items()))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
