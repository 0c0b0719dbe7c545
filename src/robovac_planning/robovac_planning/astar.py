"""A* search on the configuration-space grid (seed section 3.2.4, eqs 3.70-3.71).

g(n) = g(n-1) + c(n) (eq 3.70) is the cost so far, f(n) = g(n) + h(n) (eq 3.71) ranks
the open queue O, h is the Euclidean distance to the goal (the seed's heuristic; the
octile distance, exact on an empty 8-connected grid, is offered too). The most
promising node of O moves to the closed set C; each of its neighbours not in C whose
cost drops through it gets the node as its new parent (the re-parenting of the seed's
figure 10). O is a binary heap without decrease-key, so re-parenting pushes a second,
cheaper entry and the stale one is skipped when it surfaces: C already holds its node.

Graph: 8-connected cells; entering cell v from a neighbour costs ``step * cost[v]``,
step 1 for an edge move and ``diagonal_cost`` (sqrt 2) for a diagonal one, with
``cost`` the per-cell-length cost of config_space (inf: impassable). A diagonal move
may not cut the corner of an impassable cell: both cells it passes between must be
passable (``corner_cutting=False``), otherwise the robot's centre would graze an
inflated obstacle between two grid points. The heuristic is scaled by the cheapest
passable cost, so it never overestimates and, being a metric no longer than one
step between neighbours, is consistent: a closed node's g is final.

Speed: the loop (``_astar_core``) is compiled by numba, on the grid padded with an
impassable border (no bounds checks) and flattened, with the open queue a binary heap
of (f, h, node) rows in one float array (an entry is one cache line, moved rather than
swapped as it sifts). About 0.2 us an expansion with the call's preparation, 2-3x the
time of pyastar2d's C++ on the same graph (benchmarks/astar.py); the same loop in
CPython took 1.4-2 us. The first call in an installation compiles it (about 4 s; 0.2 s
from numba's cache on disk after): ``warm_up`` does that where a node starts.
``SearchGrid`` keeps the padded grid for repeated queries on one map. ``plan``
searches the min-pooled coarse grid first and then the fine grid only inside the
coarse path's corridor: under half the expansions.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from .config_space import (
    DEFAULT_SEARCH_FACTOR,
    PlanningConfigError,
    check_cost_grid,
)

SQRT2 = math.sqrt(2.0)
HEURISTICS = ('euclidean', 'octile', 'zero')

# (dy, dx) of the eight moves, in the order the loop tries them: the four edge moves,
# then the four diagonal ones
EDGE_MOVES = ((-1, 0), (0, -1), (0, 1), (1, 0))
DIAGONAL_MOVES = ((-1, -1), (-1, 1), (1, -1), (1, 1))
MOVES = EDGE_MOVES + DIAGONAL_MOVES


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


def _cell(cell, shape, what: str) -> tuple[int, int]:
    try:
        iy, ix = (int(c) for c in cell)
    except (TypeError, ValueError):
        raise PlanningConfigError(f'{what} must be a cell (iy, ix), got {cell!r}') from None
    if not (0 <= iy < shape[0] and 0 <= ix < shape[1]):
        raise Unreachable(f'{what}_outside', f'{what} {(iy, ix)} lies outside the {shape} grid')
    return iy, ix


class SearchGrid:
    """A cost grid prepared for A* queries (padded and flattened once).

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
        self._width = W = w + 2
        padded = np.full((h + 2, w + 2), np.inf)
        padded[1:-1, 1:-1] = cost
        self._cost = padded.ravel()
        lowest = float(cost.min())          # inf only when nothing is passable
        self.min_cost = lowest if math.isfinite(lowest) else 1.0
        self._row_steps = np.array([dy * W for dy, _ in MOVES], dtype=np.int64)
        self._column_steps = np.array([dx for _, dx in MOVES], dtype=np.int64)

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
        if not math.isfinite(self._cost[s]):
            raise Unreachable('start_blocked', f'start {(sy, sx)} is impassable')
        if not math.isfinite(self._cost[t]):
            raise Unreachable('goal_blocked', f'goal {(gy, gx)} is impassable')
        if s == t:
            return AStarResult([(sy, sx)], 0.0, 0)
        budget = max_expansions if max_expansions is not None else -1
        path_cost, flat_path, expanded = _astar_core(
            self._cost, self._row_steps, self._column_steps, W, s, t,
            HEURISTICS.index(heuristic), self.min_cost, self.diagonal_cost, self.corner_cutting,
            budget)
        if flat_path.size == 0:
            reason = 'budget' if expanded == budget else 'no_path'
            raise Unreachable(reason, f'goal {(gy, gx)} not reached from {(sy, sx)} after '
                              f'{expanded} expansions')
        iy, ix = np.divmod(flat_path, W)
        path = list(zip((iy - 1).tolist(), (ix - 1).tolist()))
        return AStarResult(path, path_cost, expanded)


@numba.njit(cache=True, inline='always')
def _heuristic(v, W, tx, ty, kind, hs, d1):
    """h of flat cell v: hs times the Euclidean (kind 0) or octile (1) distance to the
    goal (tx, ty), or 0 (2). sqrt of an exact integer sum: correctly rounded."""
    vy = v // W
    vx = v - vy * W
    ax = abs(vx - tx)
    ay = abs(vy - ty)
    if kind == 0:
        return hs * math.sqrt(float(ax * ax + ay * ay))
    if kind == 1:
        return hs * (ax + d1 * ay if ax > ay else ay + d1 * ax)
    return 0.0


@numba.njit(cache=True, inline='always')
def _before(fi, hi, vi, fj, hj, vj):
    """Heap order of entries (f, h, node)."""
    if fi != fj:
        return fi < fj
    if hi != hj:
        return hi < hj
    return vi < vj


@numba.njit(cache=True, nogil=True)
def _astar_core(cost, row_steps, column_steps, W, s, t, kind, hs, diag, corner_cutting, budget):
    """The loop on the padded flat grid. Returns (cost of the goal, the path as flat
    cells from s to t (empty if not found), expansions).

    Move k (edges for k < 4) goes from u to v = u + row_steps[k] + column_steps[k]
    (dy * W and dx). It is allowed when v is passable and, for a diagonal without
    corner cutting, so are both cells it passes between, u + its row step and u + its
    column step.

    The open queue is a binary heap of rows (f, h, node) ordered by f, then h (among
    equal f the node nearer the goal first, which on open floor walks straight down
    one of the many equally cheap paths), then node: a strict order, since a node is
    pushed again only cheaper. Node numbers are exact in float64."""
    n = cost.size
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    ty = t // W
    tx = t - ty * W
    d1 = diag - 1.0
    heap = np.empty((1024, 3))
    g[s] = 0.0
    h0 = _heuristic(s, W, tx, ty, kind, hs, d1)
    heap[0, 0], heap[0, 1], heap[0, 2] = h0, h0, s
    size = 1
    expanded = 0
    while size > 0:
        u = int(heap[0, 2])             # pop the root: the last entry sifts down
        size -= 1
        if size > 0:
            lf, lh, lv = heap[size, 0], heap[size, 1], heap[size, 2]
            i = 0
            while True:
                c = 2 * i + 1
                if c >= size:
                    break
                if c + 1 < size and _before(heap[c + 1, 0], heap[c + 1, 1], heap[c + 1, 2],
                                            heap[c, 0], heap[c, 1], heap[c, 2]):
                    c += 1
                if not _before(heap[c, 0], heap[c, 1], heap[c, 2], lf, lh, lv):
                    break
                heap[i, 0], heap[i, 1], heap[i, 2] = heap[c, 0], heap[c, 1], heap[c, 2]
                i = c
            heap[i, 0], heap[i, 1], heap[i, 2] = lf, lh, lv
        if closed[u]:
            continue                    # stale entry of a re-parented node
        if u == t:
            length = 1
            v = t
            while v != s:
                v = parent[v]
                length += 1
            path = np.empty(length, dtype=np.int64)
            v = t
            for k in range(length - 1, -1, -1):
                path[k] = v
                v = parent[v]
            return g[t], path, expanded
        if expanded == budget:
            break
        closed[u] = True
        expanded += 1
        gu = g[u]
        for k in range(8):
            v = u + row_steps[k] + column_steps[k]
            if closed[v] or not math.isfinite(cost[v]):
                continue                # in C: its g is final (h is consistent)
            if k < 4:
                ng = gu + cost[v]
            else:
                if not corner_cutting and not (math.isfinite(cost[u + row_steps[k]])
                                               and math.isfinite(cost[u + column_steps[k]])):
                    continue
                ng = gu + cost[v] * diag
            if ng < g[v]:
                g[v] = ng               # eqs 3.70-3.71: new g, new parent
                parent[v] = u
                hn = _heuristic(v, W, tx, ty, kind, hs, d1)
                if size == heap.shape[0]:
                    bigger = np.empty((2 * size, 3))
                    bigger[:size] = heap
                    heap = bigger
                nf = ng + hn            # push: sift up
                fv = float(v)
                i = size
                size += 1
                while i > 0:
                    p = (i - 1) // 2
                    if not _before(nf, hn, fv, heap[p, 0], heap[p, 1], heap[p, 2]):
                        break
                    heap[i, 0], heap[i, 1], heap[i, 2] = heap[p, 0], heap[p, 1], heap[p, 2]
                    i = p
                heap[i, 0], heap[i, 1], heap[i, 2] = nf, hn, fv
    return np.inf, np.empty(0, dtype=np.int64), expanded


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


def warm_up() -> None:
    """Compile the search loop now, so a node's first plan is not late: about 4 s the
    first time in an installation, 0.2 s from numba's cache on disk after."""
    astar(np.ones((3, 3)), (0, 0), (2, 2))


def _min_pool(cost: np.ndarray, factor: int) -> np.ndarray:
    """``config_space.coarsen(cost, factor).cost``: each factor x factor block costs its
    cheapest fine cell, inf if none is passable. Ten times faster than coarsen (which
    also finds representative cells, not needed here, and reduces over length-factor
    axes, which numpy does slowly): the minimum of the factor strided row sets, then of
    the factor strided column sets."""
    h, w = cost.shape
    ch, cw = -(-h // factor), -(-w // factor)
    padded = np.full((ch * factor, cw * factor), np.inf)
    padded[:h, :w] = cost
    rows = padded[0::factor]
    for k in range(1, factor):
        rows = np.minimum(rows, padded[k::factor])
    pooled = rows[:, 0::factor]
    for k in range(1, factor):
        pooled = np.minimum(pooled, rows[:, k::factor])
    return pooled


def _grow(blocks: np.ndarray, steps: int) -> np.ndarray:
    """``blocks`` dilated ``steps`` times by the 3 x 3 square, done as a dilation along
    rows and one along columns (scipy's binary_dilation takes 20x as long on these
    small arrays)."""
    for _ in range(steps):
        grown = blocks.copy()
        grown[1:] |= blocks[:-1]
        grown[:-1] |= blocks[1:]
        blocks = grown.copy()
        blocks[:, 1:] |= grown[:, :-1]
        blocks[:, :-1] |= grown[:, 1:]
    return blocks


def plan(cost_grid, start, goal, factor: int = DEFAULT_SEARCH_FACTOR, *,
         heuristic: str = 'euclidean', corridor_blocks: int = 1) -> AStarResult:
    """Coarse-to-fine A*: the path on the fine grid, searched inside a corridor.

    1. A* on the coarse grid of ``config_space.coarsen(cost_grid, factor)``: min-pooled,
       so every fine path has a coarse image and a coarse failure is final
       (Unreachable('no_path')).
    2. A* on the fine grid restricted to the coarse path's blocks grown by
       ``corridor_blocks``, cropped to their bounding box.
    3. Should the corridor be closed (a coarse move the fine grid does not allow),
       A* on the whole fine grid.
    The result is a valid fine path (no impassable cell, no cut corner); it is optimal
    within the corridor, which is nearly always optimal overall.

    The defaults (factor 3, one block of margin: a corridor about 9 cells wide) are the
    cheapest setting measured that stays optimal on the benchmark rooms
    (benchmarks/astar.py --sweep): with 0 blocks the corridor is closed at every coarse
    diagonal (no corner cutting), so plan falls back to the whole grid; 2 blocks are
    slower; factors 2 and 4 are slower or miss the optimum more often. A margin of 1 or
    2 fine cells around the coarse path instead of a whole block missed the optimum on
    most 80 and 200 m^2 pairs (the fine search expands about 90% of the corridor, so its
    width is its cost).
    """
    cost = check_cost_grid(cost_grid)
    start = _cell(start, cost.shape, 'start')
    goal = _cell(goal, cost.shape, 'goal')
    if isinstance(factor, bool) or not isinstance(factor, (int, np.integer)) or factor < 1:
        raise PlanningConfigError(f'factor must be an integer >= 1, got {factor!r}')
    if isinstance(corridor_blocks, bool) or not isinstance(corridor_blocks, (int, np.integer)) \
            or corridor_blocks < 0:
        raise PlanningConfigError('corridor_blocks must be an integer >= 0, '
                                  f'got {corridor_blocks!r}')
    if not np.isfinite(cost[start]):
        raise Unreachable('start_blocked', f'start {start} is impassable')
    if not np.isfinite(cost[goal]):
        raise Unreachable('goal_blocked', f'goal {goal} is impassable')
    if factor == 1:
        return astar(cost, start, goal, heuristic=heuristic)
    f = int(factor)
    rough = astar(_min_pool(cost, f), (start[0] // f, start[1] // f), (goal[0] // f, goal[1] // f),
                  heuristic=heuristic)
    # the corridor in blocks, cropped to its bounding box before it is scaled to fine
    # cells (CoarseGrid.fine_mask would scale the whole grid)
    blocks = np.zeros((-(-cost.shape[0] // f), -(-cost.shape[1] // f)), dtype=bool)
    cells = np.asarray(rough.path)
    blocks[cells[:, 0], cells[:, 1]] = True
    blocks = _grow(blocks, int(corridor_blocks))
    rows = np.flatnonzero(blocks.any(axis=1))
    cols = np.flatnonzero(blocks.any(axis=0))
    by0, by1, bx0, bx1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    y0, x0 = by0 * f, bx0 * f
    y1, x1 = min(by1 * f, cost.shape[0]), min(bx1 * f, cost.shape[1])
    inside = np.repeat(np.repeat(blocks[by0:by1, bx0:bx1], f, axis=0), f, axis=1)
    window = np.where(inside[:y1 - y0, :x1 - x0], cost[y0:y1, x0:x1], np.inf)
    try:
        fine = astar(window, (start[0] - y0, start[1] - x0), (goal[0] - y0, goal[1] - x0),
                     heuristic=heuristic)
    except Unreachable:
        whole = astar(cost, start, goal, heuristic=heuristic)
        return AStarResult(whole.path, whole.cost,
                           whole.expanded + rough.expanded)
    path = [(iy + y0, ix + x0) for iy, ix in fine.path]
    return AStarResult(path, fine.cost, fine.expanded + rough.expanded)
