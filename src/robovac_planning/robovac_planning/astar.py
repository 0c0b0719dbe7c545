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
corner cut) is precomputed with numpy as an 8-bit mask (low nibble: edge moves, high
nibble: diagonals) that indexes a table of (flat offsets, entering costs) for its edge
and its diagonal moves, so the inner loop touches only legal neighbours and needs no
multiplication; g is a flat list, the closed set a bytearray, the parents a dict of
the touched nodes, the entering costs memoryviews of the padded array (list-speed
indexing without an O(n) conversion): all far cheaper to index than numpy scalars.
That leaves about 1.4 us per expansion in CPython 3.11, of which the heap's tuple
comparisons take some 40%: 10-20x what pyastar2d's C++ needs per query on the same
graph (benchmarks/astar.py). ``SearchGrid`` keeps the preparation for repeated queries
on one map. ``plan`` searches the min-pooled coarse grid first and then the fine grid
only inside the coarse path's corridor: under half the expansions, 6-10x pyastar2d.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from heapq import heappop, heappush

import numpy as np

from .config_space import (
    DEFAULT_SEARCH_FACTOR,
    PlanningConfigError,
    check_cost_grid,
)

SQRT2 = math.sqrt(2.0)
HEURISTICS = ('euclidean', 'octile', 'zero')

# (dy, dx) of the eight moves; bit k of a cell's mask allows move k: the low four bits
# the edge moves, the high four the diagonal ones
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


def _subsets(moves, width: int) -> list:
    """For each 4-bit mask over ``moves``, the flat offsets of the moves it allows (built
    by doubling: the masks with bit k set are those without it plus move k)."""
    subsets = [()]
    for dy, dx in moves:
        subsets += [s + (dy * width + dx,) for s in subsets]
    return subsets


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
        W = self._width = w + 2
        padded = np.full((h + 2, w + 2), np.inf)
        padded[1:-1, 1:-1] = cost
        lowest = float(cost.min())          # inf only when nothing is passable
        self.min_cost = lowest if math.isfinite(lowest) else 1.0
        # move masks on the flattened padded grid: contiguous 1-D slices, where a move
        # (dy, dx) is the flat offset dy * W + dx. ``inner`` covers every cell that has
        # all eight neighbours inside the array: the grid's cells, and border cells
        # whose (meaningless) masks are never read since no search reaches them
        n = padded.size
        ok = np.isfinite(padded).ravel().view(np.uint8)
        a, b = W + 1, n - W - 1

        def ok_at(dy, dx):
            return ok[a + dy * W + dx:b + dy * W + dx]

        mask = np.zeros(n, dtype=np.uint8)
        inner = mask[a:b]
        for k, (dy, dx) in enumerate(MOVES):
            allowed = ok_at(dy, dx)
            if dy and dx and not corner_cutting:
                allowed = allowed & ok_at(dy, 0) & ok_at(0, dx)
            inner |= allowed << k
        # what entering a cell costs by an edge and by a diagonal move. A memoryview
        # indexes like a list (a Python float per item) without the O(n) conversion of
        # tolist(), which would cost more than it saves; the mask is bytes
        self._cost = memoryview(padded.ravel())
        diagonal = self._cost if self.diagonal_cost == 1.0 else \
            memoryview((padded * self.diagonal_cost).ravel())
        self._mask = mask.tobytes()
        # per mask: ((edge offsets, edge entering cost), (diagonal offsets, diagonal
        # entering cost)), so the loop needs no multiplication and no move kind test
        edges = [(offsets, self._cost) for offsets in _subsets(EDGE_MOVES, W)]
        diagonals = [(offsets, diagonal) for offsets in _subsets(DIAGONAL_MOVES, W)]
        self._moves = tuple((e, d) for d in diagonals for e in edges)   # index: mask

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
    """The loop. Returns (cost of the goal or None, parent map, expansions).

    cost: padded flat costs (only for its length); mask: a move mask per cell; moves: per
    mask the (offsets, entering costs) of its edge and of its diagonal moves."""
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
    euclidean = heuristic == 'euclidean'
    octile = heuristic == 'octile'
    g[s] = 0.0
    sy, sx = divmod(s, W)
    if euclidean:
        h0 = hs * hypot(sx - tx, sy - ty)
    elif octile:
        ax, ay = abs(sx - tx), abs(sy - ty)
        h0 = hs * (ax + d1 * ay if ax > ay else ay + d1 * ax)
    else:
        h0 = 0.0
    # entries (f, h, node): among equal f the node nearer the goal first, which on
    # open floor walks straight down one of the many equally cheap paths
    heap = [(h0, h0, s)]
    expanded = 0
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
        for offsets, entering in moves[mask[u]]:
            for off in offsets:
                v = u + off
                if closed[v]:
                    continue        # in C: its g is final (h is consistent)
                ng = gu + entering[v]
                if ng < g[v]:
                    g[v] = ng       # eqs 3.70-3.71: new g, new parent
                    parent[v] = u
                    vy, vx = divmod(v, W)
                    if euclidean:
                        hv = hs * hypot(vx - tx, vy - ty)
                    elif octile:
                        ax = abs(vx - tx)
                        ay = abs(vy - ty)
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
