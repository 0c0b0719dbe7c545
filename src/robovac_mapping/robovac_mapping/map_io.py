"""Maps on disk in the ROS map_server format: a PGM image plus a YAML description.

Why this format: it is what nav2's map_server / map_saver, RViz tooling and every ROS
user already read, so a map the robot made can be inspected, served to a planner or
fed back to the robot. The rules followed here are nav2's (Jazzy) map_io:

* The image's top row is the map's highest y: rows are flipped both ways.
* ``trinary``: occ = 1 - shade (shade = pixel / maxval; negate swaps); occ >
  occupied_thresh is 100, occ < free_thresh is 0, anything else -1.
* ``scale``: as trinary, but occupancies between the thresholds map linearly to
  rint((occ - free) / (occupied - free) * 100); only a transparent pixel is unknown.
* ``raw``: the pixel value is the cell value, 0..100; anything else is -1.

Writing. A PGM has no alpha channel, so in ``scale`` mode it cannot hold an unknown
cell at all (nav2's map_saver warns about exactly this), and a map with -1 is
refused in that mode. The default is therefore ``raw``: the only mode in which a PGM
round-trips every value exactly (-1 as 255) and map_server reads it the same way; its
picture is dark (0..100 of 255). ``trinary`` writes the familiar picture (254 free,
0 occupied, 205 unknown) but keeps only the three values; its YAML says free_thresh
0.196, not 0.25, because with 0.25 the unknown grey 205 (occ 0.196) would read back
as *free* (the ROS 2 map_saver bug fixed in nav2 PR 5278). ``scale`` (maps without
unknown cells) inverts map_server's formula so values come back within 1.

Reading accepts binary (P5) and ASCII (P2) PGM, 8 or 16 bit, and the three modes.
Every fault in a file raises MappingError naming the file and the fault.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import yaml

from robovac_mapping.errors import MappingError
from robovac_mapping.log_odds_grid import OCCUPIED, UNKNOWN, as_occupancy

MODES = ('trinary', 'scale', 'raw')
TRINARY_FREE, TRINARY_OCCUPIED, TRINARY_UNKNOWN = 254, 0, 205
TRINARY_FREE_THRESH = 0.196        # just below occ(205) = 0.19608: 205 reads as unknown
RAW_UNKNOWN = 255


def save_map(stem_path, occupancy_int8, resolution: float, origin_xy_yaw, mode: str = 'raw',
             occupied_thresh: float = 0.65, free_thresh: float = 0.25) -> tuple[Path, Path]:
    """Write ``<stem>.pgm`` (P5, 8 bit) and ``<stem>.yaml``; returns (yaml_path, pgm_path).

    ``occupancy_int8`` is [row = iy, col = ix] with -1 or 0..100 (OccupancyGrid data);
    ``origin_xy_yaw`` the world pose of cell (0, 0)'s lower-left corner. In ``trinary``
    mode the thresholds decide which values are written as free / occupied.
    """
    occ = as_occupancy(occupancy_int8)
    resolution = float(resolution)
    if not (math.isfinite(resolution) and resolution > 0.0):
        raise MappingError(f'resolution must be finite and > 0, got {resolution}')
    origin = _origin(origin_xy_yaw, 'origin_xy_yaw')
    if mode not in MODES:
        raise MappingError(f'mode must be one of {MODES}, got {mode!r}')
    if not 0.0 <= free_thresh < occupied_thresh <= 1.0:
        raise MappingError(f'need 0 <= free_thresh < occupied_thresh <= 1, got '
                           f'{free_thresh}, {occupied_thresh}')

    if mode == 'raw':
        pixels = np.where(occ < 0, RAW_UNKNOWN, occ)
        yaml_free = free_thresh
    elif mode == 'trinary':
        free_int, occ_int = round(free_thresh * 100.0), round(occupied_thresh * 100.0)
        pixels = np.full(occ.shape, TRINARY_UNKNOWN)
        pixels[(occ >= 0) & (occ <= free_int)] = TRINARY_FREE
        pixels[occ >= occ_int] = TRINARY_OCCUPIED
        yaml_free = TRINARY_FREE_THRESH
    else:
        if np.any(occ < 0):
            raise MappingError("mode 'scale' needs an alpha channel for unknown cells, which a "
                               "PGM lacks; save with mode 'raw' or 'trinary'")
        level = free_thresh + occ / 100.0 * (occupied_thresh - free_thresh)
        pixels = np.rint(255.0 * (1.0 - level))
        pixels[occ == 0] = TRINARY_FREE
        pixels[occ == OCCUPIED] = 0
        yaml_free = free_thresh
    image = np.flipud(pixels).astype(np.uint8)          # top row = highest y

    stem = Path(stem_path)
    if stem.suffix in ('.pgm', '.yaml'):
        stem = stem.with_suffix('')
    pgm_path, yaml_path = Path(f'{stem}.pgm'), Path(f'{stem}.yaml')
    header = (f'P5\n# CREATOR: robovac_mapping map_io {resolution:.3f} m/pix\n'
              f'{image.shape[1]} {image.shape[0]}\n255\n').encode('ascii')
    _write_atomic(pgm_path, header + image.tobytes())
    text = (f'image: {pgm_path.name}\n'
            f'mode: {mode}\n'
            f'resolution: {resolution!r}\n'
            f'origin: [{origin[0]!r}, {origin[1]!r}, {origin[2]!r}]\n'
            f'negate: 0\n'
            f'occupied_thresh: {float(occupied_thresh)!r}\n'
            f'free_thresh: {float(yaml_free)!r}\n')
    _write_atomic(yaml_path, text.encode('utf-8'))
    return yaml_path, pgm_path


def load_map(yaml_path):
    """Read a map_server map: returns (occupancy int8 [row = iy, col = ix], resolution,
    (origin_x, origin_y, origin_yaw))."""
    yaml_path = Path(yaml_path)
    meta = _read_yaml(yaml_path)
    image = meta['image']
    pgm_path = Path(image) if os.path.isabs(image) else yaml_path.parent / image
    shade = _read_pgm(pgm_path)
    mode, negate = meta['mode'], meta['negate']
    occ_th, free_th = meta['occupied_thresh'], meta['free_thresh']
    if mode == 'raw':                                    # nav2 ignores negate here
        value = np.rint(shade * 255.0)
        occ = np.where((value >= 0) & (value <= OCCUPIED), value, UNKNOWN)
    else:
        p = shade if negate else 1.0 - shade
        occ = np.full(shade.shape, UNKNOWN, dtype=float)
        if mode == 'scale':
            occ = np.rint((p - free_th) / (occ_th - free_th) * 100.0)
        occ[p > occ_th] = OCCUPIED
        occ[p < free_th] = 0
    return np.flipud(occ).astype(np.int8), meta['resolution'], meta['origin']


# ---------------------------------------------------------------------- helpers

def _origin(value, where):
    try:
        origin = tuple(float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise MappingError(f'{where}: origin must be [x, y, yaw], got {value!r}') from exc
    if len(origin) != 3 or not all(math.isfinite(v) for v in origin):
        raise MappingError(f'{where}: origin must be 3 finite numbers [x, y, yaw], '
                           f'got {value!r}')
    return origin


def _write_atomic(path: Path, data: bytes) -> None:
    """Write via a temporary file, so a reader never sees half a map."""
    tmp = path.with_name(path.name + '.tmp')
    try:
        with open(tmp, 'wb') as f:
            f.write(data)
        os.replace(tmp, path)
    except OSError as exc:
        raise MappingError(f'{path}: cannot write: {exc}') from exc


def _read_yaml(path: Path) -> dict:
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise MappingError(f'{path}: cannot read: {exc}') from exc
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise MappingError(f'{path}: not valid YAML: {exc}') from exc
    if not isinstance(doc, dict):
        raise MappingError(f'{path}: expected a mapping of map_server keys, got '
                           f'{type(doc).__name__}')
    for key in ('image', 'resolution', 'origin', 'occupied_thresh', 'free_thresh'):
        if key not in doc:
            raise MappingError(f'{path}: missing key {key!r}')
    if not isinstance(doc['image'], str) or not doc['image']:
        raise MappingError(f'{path}: image must be a file name, got {doc["image"]!r}')
    mode = doc.get('mode', 'trinary')                    # map_server's default
    if mode not in MODES:
        raise MappingError(f'{path}: mode must be one of {MODES}, got {mode!r}')
    out = {'image': doc['image'], 'mode': mode, 'origin': _origin(doc['origin'], str(path))}
    for key in ('resolution', 'occupied_thresh', 'free_thresh'):
        value = doc[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value):
            raise MappingError(f'{path}: {key} must be a finite number, got {value!r}')
        out[key] = float(value)
    if out['resolution'] <= 0.0:
        raise MappingError(f'{path}: resolution must be > 0, got {out["resolution"]}')
    if not 0.0 <= out['free_thresh'] < out['occupied_thresh'] <= 1.0:
        raise MappingError(f'{path}: need 0 <= free_thresh < occupied_thresh <= 1, got '
                           f'{out["free_thresh"]}, {out["occupied_thresh"]}')
    negate = doc.get('negate', 0)
    if negate not in (0, 1, True, False):
        raise MappingError(f'{path}: negate must be 0 or 1, got {negate!r}')
    out['negate'] = bool(negate)
    return out


def _read_pgm(path: Path) -> np.ndarray:
    """Shade in [0, 1] per pixel, image order (row 0 = top), from a P5 or P2 file."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise MappingError(f'{path}: cannot read the map image: {exc}') from exc
    magic = data[:2]
    if magic not in (b'P5', b'P2'):
        raise MappingError(f'{path}: not a PGM (magic {magic!r}, expected P5 or P2)')
    # Header: magic, width, height, maxval, separated by whitespace and # comments.
    fields, pos = [], 2
    while len(fields) < 3:
        while pos < len(data) and (data[pos:pos + 1].isspace() or data[pos:pos + 1] == b'#'):
            if data[pos:pos + 1] == b'#':
                end = data.find(b'\n', pos)
                pos = len(data) if end < 0 else end
            pos += 1
        start = pos
        while pos < len(data) and not data[pos:pos + 1].isspace() and data[pos:pos + 1] != b'#':
            pos += 1
        token = data[start:pos]
        if not token.isdigit():
            raise MappingError(f'{path}: bad PGM header field {token!r}')
        fields.append(int(token))
    width, height, maxval = fields
    if width < 1 or height < 1 or not 1 <= maxval <= 65535:
        raise MappingError(f'{path}: bad PGM size {width} x {height} or maxval {maxval}')
    count = width * height
    if magic == b'P5':
        if pos >= len(data) or not data[pos:pos + 1].isspace():
            raise MappingError(f'{path}: PGM header not followed by whitespace')
        body = data[pos + 1:]
        dtype = np.dtype('u1') if maxval < 256 else np.dtype('>u2')
        if len(body) < count * dtype.itemsize:
            raise MappingError(f'{path}: truncated PGM: {len(body)} bytes of pixels, '
                               f'expected {count * dtype.itemsize}')
        pixels = np.frombuffer(body, dtype=dtype, count=count)
    else:
        try:
            pixels = np.array(data[pos:].split(), dtype=np.int64)
        except ValueError as exc:
            raise MappingError(f'{path}: bad ASCII PGM pixel: {exc}') from exc
        if pixels.size < count:
            raise MappingError(f'{path}: truncated PGM: {pixels.size} pixels, expected {count}')
        pixels = pixels[:count]
    if np.any(pixels > maxval):
        raise MappingError(f'{path}: pixel values exceed maxval {maxval}')
    return pixels.reshape(height, width).astype(float) / maxval
