"""Draw a run's occupancy map, coverage map and paths as one PNG.

    robovac-map-image DIR [-o DIR/map.png] [--scale N] [--no-truth]

DIR is a run folder written by ``robovac-bringup --out DIR``: map.yaml (+ .pgm) is
required; map_coverage.yaml, estimate.csv (the UKF's path, odom frame = map frame)
and ground_truth.csv (world frame, moved into the odom frame, whose origin is the
first ground-truth pose) are drawn when present.

Colours: unknown grey 205, occupancy p in 0..100 as grey 255 * (1 - p / 100) (free
white, occupied black), cleaned cells tinted light green, the estimate red, the ground
truth blue. The legend sits in a strip below the map, so map pixels start at (0, 0):
cell (ix, iy) covers columns ix*scale.. and rows (H - 1 - iy)*scale.. (row 0 of the
grid is the lowest y, the image's top row the highest).
"""
from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from robovac_mapping.errors import MappingError
from robovac_mapping.map_io import load_map

UNKNOWN_GREY = 205
CLEANED_TINT = np.array([0.75, 0.95, 0.75])      # white -> (191, 242, 191)
COLOURS = {'estimate': (220, 30, 30), 'ground truth': (30, 60, 220)}
OTHER_COLOURS = [(240, 140, 0), (150, 40, 180), (0, 150, 150)]
LEGEND_ROW = 14                                  # pixels per legend line


def render(occupancy, coverage, resolution: float, origin_xy, paths: dict | None = None,
           scale: int = 4) -> Image.Image:
    """RGB picture of ``occupancy`` (int [row = iy, col = ix], -1 or 0..100) with the
    cells where ``coverage`` is 100 tinted green (coverage may be None) and each
    ``paths[name] = (xs, ys)`` (metres, the map's frame) drawn as a polyline."""
    occ = np.asarray(occupancy).astype(np.int16)
    if occ.ndim != 2 or occ.size == 0:
        raise ValueError(f'occupancy must be a non-empty 2-D array, got shape {occ.shape}')
    if int(scale) < 1:
        raise ValueError(f'scale must be >= 1, got {scale}')
    scale, paths = int(scale), paths or {}
    grey = np.where(occ < 0, UNKNOWN_GREY, np.rint(255.0 * (1.0 - np.clip(occ, 0, 100) / 100.0)))
    rgb = np.repeat(grey[:, :, None], 3, axis=2)
    if coverage is not None:
        cov = np.asarray(coverage)
        if cov.shape != occ.shape:
            raise ValueError(f'coverage shape {cov.shape} differs from the map {occ.shape}')
        rgb[cov == 100] *= CLEANED_TINT
    rgb = np.flipud(np.rint(rgb)).astype(np.uint8)            # top row = highest y
    rgb = rgb.repeat(scale, axis=0).repeat(scale, axis=1)
    height, width = rgb.shape[:2]

    names = list(paths) + (['cleaned'] if coverage is not None else [])
    legend_h = LEGEND_ROW * len(names) + 4 if names else 0
    image = Image.new('RGB', (width, height + legend_h), (255, 255, 255))
    image.paste(Image.fromarray(rgb, 'RGB'), (0, 0))
    draw = ImageDraw.Draw(image)
    colours, line_width = {}, 2 * (scale // 4) + 1       # odd: centred on the path
    for i, (name, (xs, ys)) in enumerate(paths.items()):
        colours[name] = COLOURS.get(name, OTHER_COLOURS[i % len(OTHER_COLOURS)])
        # Pixel k spans [k, k + 1) in these coordinates; Pillow puts k at its centre.
        px = (np.asarray(xs, float) - origin_xy[0]) / resolution * scale - 0.5
        py = height - (np.asarray(ys, float) - origin_xy[1]) / resolution * scale - 0.5
        points = [(float(u), float(v)) for u, v in zip(px, py)
                  if math.isfinite(u) and math.isfinite(v)]
        if len(points) == 1:                             # a dot, as wide as a line
            (u, v), r = points[0], line_width / 2
            draw.ellipse([u - r, v - r, u + r, v + r], fill=colours[name])
        elif points:
            draw.line(points, fill=colours[name], width=line_width, joint='curve')

    font = ImageFont.load_default()
    for i, name in enumerate(names):
        y = height + 2 + i * LEGEND_ROW
        if name in colours:
            draw.line([(4, y + 6), (20, y + 6)], fill=colours[name], width=3)
        else:
            draw.rectangle([4, y + 1, 20, y + 11], fill=tuple(int(c) for c in 255 * CLEANED_TINT),
                           outline=(0, 0, 0))
        draw.text((26, y), name, fill=(0, 0, 0), font=font)
    return image


# ---------------------------------------------------------------------------- command line

def read_csv_columns(path: Path, columns) -> dict[str, np.ndarray]:
    """The named float columns of a CSV with a header row; SystemExit on any fault."""
    try:
        with open(path, newline='', encoding='utf-8') as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise SystemExit(f'robovac-map-image: {path}: cannot read: {exc}') from exc
    if not rows:
        raise SystemExit(f'robovac-map-image: {path}: no data rows')
    missing = [c for c in columns if c not in rows[0]]
    if missing:
        raise SystemExit(f'robovac-map-image: {path}: missing column(s) {", ".join(missing)}')
    out = {c: np.empty(len(rows)) for c in columns}
    for line, row in enumerate(rows, start=2):
        for c in columns:
            try:
                out[c][line - 2] = float(row[c])
            except (TypeError, ValueError):
                raise SystemExit(f'robovac-map-image: {path}: line {line}: column {c!r} is '
                                 f'not a number: {row[c]!r}') from None
    return out


def truth_in_odom(truth: dict[str, np.ndarray]):
    """Ground truth (world frame) in the odom frame: R(-yaw0) (p - p0), p0 the first pose."""
    dx, dy = truth['x'] - truth['x'][0], truth['y'] - truth['y'][0]
    c, s = math.cos(truth['yaw'][0]), math.sin(truth['yaw'][0])
    return c * dx + s * dy, -s * dx + c * dy


def _load(path: Path):
    if not path.exists():
        raise SystemExit(f'robovac-map-image: {path}: no such file')
    try:
        return load_map(path)
    except MappingError as exc:
        raise SystemExit(f'robovac-map-image: {exc}') from exc


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='robovac-map-image', description=__doc__.split('\n')[0])
    parser.add_argument('dir', type=Path, help='run folder (robovac-bringup --out DIR)')
    parser.add_argument('-o', '--output', type=Path, help='PNG to write (default DIR/map.png)')
    parser.add_argument('--scale', type=int, default=4, help='pixels per map cell (default 4)')
    parser.add_argument('--no-truth', action='store_true', help='do not draw the ground truth')
    args = parser.parse_args(argv)
    if args.scale < 1:
        parser.error(f'--scale must be >= 1, got {args.scale}')
    if not args.dir.is_dir():
        raise SystemExit(f'robovac-map-image: {args.dir}: not a directory')

    occ, resolution, (ox, oy, oyaw) = _load(args.dir / 'map.yaml')
    coverage = None
    if (args.dir / 'map_coverage.yaml').exists():
        coverage, cov_res, cov_origin = _load(args.dir / 'map_coverage.yaml')
        if coverage.shape != occ.shape or cov_res != resolution \
                or tuple(cov_origin) != (ox, oy, oyaw):
            raise SystemExit(f'robovac-map-image: {args.dir / "map_coverage.yaml"}: not the '
                             f'same grid as map.yaml (shape, resolution or origin differ)')

    paths = {}
    if (args.dir / 'estimate.csv').exists():
        est = read_csv_columns(args.dir / 'estimate.csv', ('x', 'y'))
        paths['estimate'] = est['x'], est['y']
    if not args.no_truth and (args.dir / 'ground_truth.csv').exists():
        paths['ground truth'] = truth_in_odom(
            read_csv_columns(args.dir / 'ground_truth.csv', ('x', 'y', 'yaw')))
    if oyaw:                       # a rotated grid: paths into the grid's own axes
        c, s = math.cos(oyaw), math.sin(oyaw)
        paths = {name: (c * (xs - ox) + s * (ys - oy), -s * (xs - ox) + c * (ys - oy))
                 for name, (xs, ys) in paths.items()}
        ox = oy = 0.0

    image = render(occ, coverage, resolution, (ox, oy), paths, scale=args.scale)
    output = args.output or args.dir / 'map.png'
    try:
        image.save(output, format='PNG')
    except OSError as exc:
        raise SystemExit(f'robovac-map-image: {output}: cannot write: {exc}') from exc
    print(f'wrote {output} ({image.width} x {image.height})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
