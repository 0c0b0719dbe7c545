"""A/B of LocalizationConfig settings on recorded runs: the double UKF with the
defaults against the same with NAME=VALUE (several: all of them together), both fed
the bags in arrival order.

    .venv/bin/python benchmarks/localization_ab.py NAME=VALUE [NAME=VALUE ...] RUN_DIR [...]

e.g. ``mag_field_correlation_m=0`` (the field as a plain random walk, before 5db80c7).
RUN_DIR is a bench-motion run or a ``robovac-bringup --out`` folder (bag/ and
ground_truth.csv). For each run and both settings it prints the ATE RMSE and the mean
and largest heading error (rad) against ground truth, then the means over the runs.
Offline and deterministic: a clean A/B where two live runs of one commit differ.
"""
from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
from localization import replay, score
from lockstep_runs import read_ground_truth, to_odom
from mag_sync_ab import samples_in_arrival_order
from robovac_localization.localizer import MeasurementSync
from robovac_localization.models import LocalizationConfig


def heading_errors(est: np.ndarray, gt: np.ndarray) -> tuple[float, float]:
    """Mean and largest |heading error| (rad) at the ground truth's times."""
    inside = (gt[:, 0] >= est[0, 0]) & (gt[:, 0] <= est[-1, 0])
    theta = np.interp(gt[inside, 0], est[:, 0], np.unwrap(est[:, 3]))
    err = np.abs(np.angle(np.exp(1j * (theta - gt[inside, 3]))))
    return float(err.mean()), float(err.max())


def parse_setting(text: str) -> tuple[str, object]:
    name, sep, value = text.partition('=')
    fields = {f.name: f for f in dataclasses.fields(LocalizationConfig)}
    if not sep or name not in fields:
        raise SystemExit(f'expected NAME=VALUE with NAME a LocalizationConfig field, got {text!r}')
    kind = type(getattr(LocalizationConfig(), name))
    if kind is bool:
        return name, value.lower() in ('1', 'true', 'yes')
    try:
        return name, kind(value)
    except ValueError:
        raise SystemExit(f'{name} takes a {kind.__name__}, got {value!r}') from None


def main(argv) -> int:
    settings = [a for a in argv if '=' in a and not Path(a).exists()]
    folders = [a for a in argv if a not in settings]
    if not settings or not folders:
        print(__doc__, file=sys.stderr)
        return 2
    changed = dict(parse_setting(a) for a in settings)
    configs = {'default': LocalizationConfig(),
               ','.join(f'{k}={v}' for k, v in changed.items()): LocalizationConfig(**changed)}
    totals = {label: [] for label in configs}
    print(f'{"run":32} ' + ' | '.join(f'{label + ": ATE cm, |dth| mean, max":>44}'
                                      for label in configs))
    for folder in map(Path, folders):
        gt = to_odom(read_ground_truth(folder))
        samples, _ = samples_in_arrival_order(folder / 'bag', MeasurementSync().mag_wait_s)
        cols = []
        for label, config in configs.items():
            est, failure, _ = replay(samples, 'double', config)
            if failure:
                print(f'{folder.name}: {label} stopped early: {failure}', file=sys.stderr)
            ate = score(est, gt)['ate_rmse_m']
            mean, worst = heading_errors(est, gt)
            totals[label].append((ate, mean))
            cols.append(f'{ate * 100:8.1f} {mean:8.3f} {worst:8.3f}')
        print(f'{folder.name:32} ' + ' | '.join(f'{c:>44}' for c in cols), flush=True)
    for label, rows in totals.items():
        a = np.array(rows)
        print(f'{label}: mean ATE {a[:, 0].mean() * 100:.2f} cm, mean |dth| '
              f'{a[:, 1].mean():.4f} rad over {len(a)} runs')
    return 0 if all(math.isfinite(v) for rows in totals.values() for r in rows for v in r) else 1


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
