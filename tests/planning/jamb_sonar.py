"""A ray-cast model of the side sonars facing a wall's gap, for the crossing tests:
independent of crossing.py's own geometry (rays fanned across the cone, nearest hit
of the jamb on each sonar's side, its front face and its face along the passage)."""
from __future__ import annotations

import math


def _ray_hit(px, py, angle, a, b):
    """Distance along the ray from (px, py) at angle to segment a-b (inf: none)."""
    ex, ey = math.cos(angle), math.sin(angle)
    dx, dy = b[0] - a[0], b[1] - a[1]
    den = ex * dy - ey * dx
    if abs(den) < 1e-12:
        return math.inf
    wx, wy = a[0] - px, a[1] - py
    t = (wx * dy - wy * dx) / den          # along the ray
    u = (wx * ey - wy * ex) / den          # along the segment
    return t if t > 0 and 0.0 <= u <= 1.0 else math.inf


def side_sonar_ranges(true_pose, sonars, face_x=1.95, back_x=2.05, y_left=1.70,
                      y_right=1.30):
    """What the 'left' and 'right' sonars (safety.SonarMount) read from true_pose facing
    the gap of a wall from face_x to back_x between y_right and y_left: the nearest
    hit of rays fanned every 0.25 degrees across the cone with the jamb on their side,
    else no echo (inf)."""
    x, y, th = true_pose
    jambs = {'left': [((face_x, y_left), (face_x, y_left + 0.5)),
                      ((face_x, y_left), (back_x, y_left))],
             'right': [((face_x, y_right), (face_x, y_right - 0.5)),
                       ((face_x, y_right), (back_x, y_right))]}
    out = {}
    for name in ('left', 'right'):
        m = sonars[name]
        px = x + math.cos(th) * m.x - math.sin(th) * m.y
        py = y + math.sin(th) * m.x + math.cos(th) * m.y
        half = m.field_of_view / 2.0
        best = math.inf
        for k in range(121):
            angle = th + m.yaw - half + 2.0 * half * k / 120
            for a, b in jambs[name]:
                best = min(best, _ray_hit(px, py, angle, a, b))
        out[name] = best
    return out
