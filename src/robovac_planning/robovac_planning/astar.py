"""A* search on the configuration-space grid (seed section 3.2.4, eqs 3.70-3.71).

g(n) = g(n-1) + c(n) (eq 3.70) is the cost so far, f(n) = g(n) + h(n) (eq 3.71) ranks
the open queue O, h is the Euclidean distance to the goal (the seed's heuristic; the
octile distance, exact on an empty 8-connected grid, is offered too). The most
promising node of O moves to the closed set C; each of its neighbours not in C whose
cost drops through it gets the node as its new parent (the re-parenting of the seed's
figure 10). O is a binary heap (heapq) without decrease-key, so re-parenting pushes a
second, cheaper entry and the stale one is skipped when it surfaces: C already holds
its node.

Graph: 8-connected cells; entering cell v from a neighbour costs ``step * cost[v]``,
step 1 for an edge move and ``diagonal_cost`` (sqrt 2) for a diagonal one, with
``cost`` the per-cell-length cost of config_space (inf: impassable). A diagonal move
may not cut the corner of an impassable cell: both cells it passes between must be
passable (``corner_cutting=False``), otherwise the robot's centre would graze an
inflated obstacle between two grid points. The heuristic is scaled by the cheapest
passable cost, so it never overestimates and, being a metric no longer than one
step between neighbours, is consistent: a closed node's g is final.

Speed, in pure Python: the grid is padded with an impassable border (no bounds
checks), flattened, and for each cell the set of allowed moves (passable target, no
corner cut) is precomputed with numpy as an 8-bit mask that indexes a table of move
tuples (flat offset, step, dy, dx), so the inner loop touches only legal neighbours;
g is a flat list, the closed set a bytearray, the parents a dict of the touched nodes,
the costs a memoryview of the padded array (list-speed indexing without an O(n)
conversion): all far cheaper to index than numpy scalars. That leaves about 2 us
per expansion in CPython, some 20x what pyastar2d's C++ needs for the same graph
(benchmarks/astar.py). ``SearchGrid`` keeps the preparation for repeated queries on
one map. ``plan`` searches the coarse grid of ``config_space.coarsen`` first and then
the fine grid only inside the coarse path's corridor, about half the expansions.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from heapq import heappop, heappush

import numpy as np

from .config_space import (
    DEFAULT_SEARCH_FACTOR,
    PlanningConfigError,
    check_cost_grid,
    coarsen,
)

SQRT2 = math.sqrt(2.0)
HEURISTICS = ('euclidean', 'octile', 'zero')

# (dy, dx) of the eight moves; bit k of a cell's mask allows move k
MOVES = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


class Unreachable(Exception):
    """No path: ``reason`` is one of 'start_outside', 'goal_outside', 'start_blocked',
    'goal_blocked' (the cell is impassable in the configuration space), 'no_path'
    (start and goal lie in different connected regions) or 'budget' (max_expansions
    reached first)."""

    REASONS = ('start_outside', 'goal_outside', 'start_blocked', 'goal_blocked', 'no_path',
               'budget')

    def __init__(self, reason: str, message: str = ''):
        if reason not in self.REASONS:
            raise ValueError(f'unknown Unreachable reason {reason!r}')
        self.reason = reason
        super().__init__(f'{reason}: {message}' if message else reason)


@dataclass(frozen=True)
class AStarResult:
    """path: cells (iy, ix) from start to goal inclusive; cost: sum of its moves' costs;
    expanded: nodes moved to the closed set."""

    path: list
    cost: float
    expanded: int


@lru_cache(maxsize=32)
def _move_table(width: int, diagonal_cost: float) -> tuple:
    """For each 8-bit mask, the allowed moves as (flat offset, step, dy, dx)."""
    moves = [(dy * width + dx, diagonal_cost if dy and dx else 1.0, dy, dx) for dy, dx in MOVES]
    return tuple(tuple(m for k, m in enumerate(moves) if mask >> k & 1) for mask in range(256))


def _cell(cell, shape, what: str) -> tuple[int, int]:
    try:
        iy, ix = (int(c) for c in cell)
    except (TypeError, ValueError):
        raise PlanningConfigError(f'{what} must be a cell (iy, ix), got {cell!r}') from None
    if not (0 <= iy < shape[0] and 0 <= ix < shape[1]):
        raise Unreachable(f'{what}_outside', f'{what} {(iy, ix)} lies outside the {shape} grid')
    return iy, ix


class SearchGrid:
    """A cost grid prepared for A* queries (the moves of every cell precomputed).

    diagonal_cost: step length of a diagonal move, in [1, 2] (sqrt 2: Euclidean
    geometry; 1: pyastar2d's convention, every move costs the entered cell's weight).
    corner_cutting: allow a diagonal move between two cells of which one is impassable.
    """

    def __init__(self, cost_grid, diagonal_cost: float = SQRT2, corner_cutting: bool = False):
        cost = check_cost_grid(cost_grid)
        if not (isinstance(diagonal_cost, (int, float)) and 1.0 <= diagonal_cost <= 2.0):
            raise PlanningConfigError(f'diagonal_cost must be in [1, 2], got {diagonal_cost!r}')
        self.shape = cost.shape
        self.diagonal_cost = float(diagonal_cost)
        self.corner_cutting = bool(corner_cutting)
        h, w = cost.shape
        self._width = w + 2
        padded = np.full((h + 2, w + 2), np.inf)
        padded[1:-1, 1:-1] = cost
        ok = np.isfinite(padded)
        finite = cost[ok[1:-1, 1:-1]]
        self.min_cost = float(finite.min()) if finite.size else 1.0
        mask = np.zeros((h + 2, w + 2), dtype=np.uint8)
        core = mask[1:-1, 1:-1]
        for k, (dy, dx) in enumerate(MOVES):
            allowed = ok[1 + dy:h + 1 + dy, 1 + dx:w + 1 + dx]
            if dy and dx and not corner_cutting:
                allowed = allowed & ok[1 + dy:h + 1 + dy, 1:w + 1] & ok[1:h + 1, 1 + dx:w + 1 + dx]
            core |= allowed.view(np.uint8) << k
        # a memoryview indexes like a list (a Python float per item) without the O(n)
        # conversion of tolist(); the mask is bytes
        self._cost = memoryview(padded.ravel())
        self._mask = mask.tobytes()
        self._moves = _move_table(self._width, self.diagonal_cost)

    def passable(self, cell) -> bool:
        return math.isfinite(self._cost[(cell[0] + 1) * self._width + cell[1] + 1])

    def search(self, start, goal, heuristic: str = 'euclidean',
               max_expansions: int | None = None) -> AStarResult:
        """Cheapest path from start to goal; raises Unreachable."""
        if heuristic not in HEURISTICS:
            raise PlanningConfigError(f'heuristic must be one of {HEURISTICS}, got {heuristic!r}')
        if heuristic == 'euclidean' and self.diagonal_cost < SQRT2 - 1e-12:
            raise PlanningConfigError('the Euclidean heuristic overestimates when a diagonal '
                                      f'move costs {self.diagonal_cost} < sqrt 2: use octile')
        if max_expansions is not None and (isinstance(max_expansions, bool)
                                           or not isinstance(max_expansions, int)
                                           or max_expansions < 1):
            raise PlanningConfigError(f'max_expansions must be an int >= 1, got {max_expansions!r}')
        sy, sx = _cell(start, self.shape, 'start')
        gy, gx = _cell(goal, self.shape, 'goal')
        W = self._width
        s = (sy + 1) * W + sx + 1
        t = (gy + 1) * W + gx + 1
        cost = self._cost
        if not math.isfinite(cost[s]):
            raise Unreachable('start_blocked', f'start {(sy, sx)} is impassable')
        if not math.isfinite(cost[t]):
            raise Unreachable('goal_blocked', f'goal {(gy, gx)} is impassable')
        if s == t:
            return AStarResult([(sy, sx)], 0.0, 0)
        budget = max_expansions if max_expansions is not None else -1
        path_cost, parent, expanded = _astar_core(
            cost, self._mask, self._moves, W, s, t, heuristic, self.min_cost,
            self.diagonal_cost, budget)
        if path_cost is None:
            reason = 'budget' if expanded == budget else 'no_path'
            raise Unreachable(reason, f'goal {(gy, gx)} not reached from {(sy, sx)} after '
                              f'{expanded} expansions')
        path = []
        v = t
        while v != -1:
            iy, ix = divmod(v, W)
            path.append((iy - 1, ix - 1))
            v = parent[v]
        path.reverse()
        return AStarResult(path, path_cost, expanded)


def _astar_core(cost, mask, moves, W, s, t, heuristic, min_cost, diag, budget):
    """The loop. Returns (cost of the goal or None, parent map, expansions)."""
    n = len(cost)
    inf = math.inf
    g = [inf] * n
    parent = {s: -1}                # only touched nodes: cheaper than an n-list to build
    closed = bytearray(n)
    ty, tx = divmod(t, W)
    hs = min_cost
    d1 = diag - 1.0
    hypot = math.hypot
    push, pop = heappush, heappop
    g[s] = 0.0
    sy, sx = divmod(s, W)
    if heuristic == 'euclidean':
        h0 = hs * hypot(sx - tx, sy - ty)
    elif heuristic == 'octile':
        ax, ay = abs(sx - tx), abs(sy - ty)
        h0 = hs * (ax + d1 * ay if ax > ay else ay + d1 * ax)
    else:
        h0 = 0.0
    # entries (f, h, node): among equal f the node nearer the goal first, which on
    # open floor walks straight down one of the many equally cheap paths
    heap = [(h0, h0, s)]
    expanded = 0
    mode = HEURISTICS.index(heuristic)
    while heap:
        _, _, u = pop(heap)
        if closed[u]:
            continue                # stale entry of a re-parented node
        if u == t:
            return g[t], parent, expanded
        if expanded == budget:
            return None, parent, expanded
        closed[u] = 1
        expanded += 1
        gu = g[u]
        uy, ux = divmod(u, W)
        ey = uy - ty
        ex = ux - tx
        for off, step, dy, dx in moves[mask[u]]:
            v = u + off
            if closed[v]:
                continue            # in C: its g is final (h is consistent)
            ng = gu + step * cost[v]
            if ng < g[v]:
                g[v] = ng           # eqs 3.70-3.71: new g, new parent
                parent[v] = u
                if mode == 0:
                    hv = hs * hypot(ex + dx, ey + dy)
                elif mode == 1:
                    ax = ex + dx
                    ay = ey + dy
                    if ax < 0:
                        ax = -ax
                    if ay < 0:
                        ay = -ay
                    hv = hs * (ax + d1 * ay if ax > ay else ay + d1 * ax)
                else:
                    hv = 0.0
                push(heap, (ng + hv, hv, v))
    return None, parent, expanded


def astar(cost_grid, start, goal, *, heuristic: str = 'euclidean',
          diagonal_cost: float = SQRT2, corner_cutting: bool = False,
          max_expansions: int | None = None) -> AStarResult:
    """Cheapest 8-connected path on ``cost_grid`` (per-cell-length costs, inf
    impassable) from cell ``start`` to cell ``goal`` (both (iy, ix)).

    Returns AStarResult(path, cost, expanded); raises Unreachable when the goal cannot
    be reached (with the reason), PlanningConfigError on a malformed grid or option.
    """
    return SearchGrid(cost_grid, diagonal_cost, corner_cutting).search(
        start, goal, heuristic, max_expansions)


def plan(cost_grid, start, goal, factor: int = DEFAULT_SEARCH_FACTOR, *,
         heuristic: str = 'euclidean', corridor_blocks: int = 1) -> AStarResult:
    """Coarse-to-fine A*: the path on the fine grid, searched inside a corridor.

    1. A* on ``coarsen(cost_grid, factor)``: min-pooled, so every fine path has a
       coarse image and a coarse failure is final (Unreachable('no_path')).
    2. A* on the fine grid restricted to the coarse path's blocks grown by
       ``corridor_blocks``, cropped to their bounding box.
    3. Should the corridor be closed (a coarse move the fine grid does not allow),
       A* on the whole fine grid.
    The result is a valid fine path (no impassable cell, no cut corner); it is optimal
    within the corridor, which is nearly always optimal overall.
    """
    cost = check_cost_grid(cost_grid)
    start = _cell(start, cost.shape, 'start')
    goal = _cell(goal, cost.shape, 'goal')
    if isinstance(factor, bool) or not isinstance(factor, (int, np.integer)) or factor < 1:
        raise PlanningConfigError(f'factor must be an integer >= 1, got {factor!r}')
    if not np.isfinite(cost[start]):
        raise Unreachable('start_blocked', f'start {start} is impassable')
    if not np.isfinite(cost[goal]):
        raise Unreachable('goal_blocked', f'goal {goal} is impassable')
    if factor == 1:
        return astar(cost, start, goal, heuristic=heuristic)
    coarse = coarsen(cost, factor)
    rough = astar(coarse.cost, coarse.to_coarse(start), coarse.to_coarse(goal),
                  heuristic=heuristic)
    mask = coarse.fine_mask(rough.path, dilate=corridor_blocks)
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    y0, y1, x0, x1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    window = np.where(mask[y0:y1, x0:x1], cost[y0:y1, x0:x1], np.inf)
    try:
        fine = astar(window, (start[0] - y0, start[1] - x0), (goal[0] - y0, goal[1] - x0),
                     heuristic=heuristic)
    except Unreachable:
        whole = astar(cost, start, goal, heuristic=heuristic)
        return AStarResult(whole.path, whole.cost,
                           whole.expanded + rough.expanded)
    path = [(iy + y0, ix + x0) for iy, ix in fine.path]
    return AStarResult(path, fine.cost, fine.expanded + rough.expanded)
