"""The 8-connected grid of DESIGN section 1: moves, their costs and legality.

Cells are ``(x, y)`` with ``0 <= x < X`` (rows) and ``0 <= y < Y`` (columns); ``blocked`` is a bool
array of shape ``(X, Y)``, True on obstacle cells.
"""

from __future__ import annotations

import math

import numpy as np

Cell = tuple[int, int]

SQRT2 = math.sqrt(2.0)

#: The paper's eight actions (eq. 2), in its order; index = action id.
ACTION_NAMES = ("UP", "DOWN", "LEFT", "RIGHT", "TOP-LEFT", "TOP-RIGHT", "BOTTOM-LEFT", "BOTTOM-RIGHT")
MOVES: tuple[Cell, ...] = ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))
#: Euclidean step length of each action (eq. 3).
MOVE_COSTS: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2, SQRT2)
MOVES_ARRAY = np.array(MOVES, dtype=np.int64)
MOVE_COSTS_ARRAY = np.array(MOVE_COSTS, dtype=np.float64)


def in_grid(blocked: np.ndarray, cell: Cell) -> bool:
    """True if ``cell`` lies on the grid."""
    return 0 <= cell[0] < blocked.shape[0] and 0 <= cell[1] < blocked.shape[1]


def is_free(blocked: np.ndarray, cell: Cell) -> bool:
    """True if ``cell`` lies on the grid and is not an obstacle (eqs. 4-6)."""
    return in_grid(blocked, cell) and not blocked[cell[0], cell[1]]


def is_legal_move(blocked: np.ndarray, a: Cell, b: Cell, corner_cutting: bool) -> bool:
    """True if one action takes the AV from free cell ``a`` to ``b``.

    Without corner cutting (Moving AI convention) a diagonal also needs both orthogonal
    neighbours it squeezes between to be free.
    """
    dx, dy = b[0] - a[0], b[1] - a[1]
    if (dx, dy) == (0, 0) or abs(dx) > 1 or abs(dy) > 1 or not is_free(blocked, b):
        return False
    if dx and dy and not corner_cutting:
        return is_free(blocked, (a[0] + dx, a[1])) and is_free(blocked, (a[0], a[1] + dy))
    return True


def legal_move_table(blocked: np.ndarray, corner_cutting: bool) -> np.ndarray:
    """Bool ``(X, Y, 8)``: which action (paper order, :data:`MOVES`) is legal from each cell; False on
    obstacles. The array form of :func:`is_legal_move`, for every cell at once."""
    blocked = np.asarray(blocked, dtype=bool)
    X, Y = blocked.shape
    free = np.zeros((X + 2, Y + 2), dtype=bool)  # a border of blocked cells: no move leaves the grid
    free[1:-1, 1:-1] = ~blocked
    out = np.zeros((X, Y, 8), dtype=bool)
    for a, (dx, dy) in enumerate(MOVES):
        ok = free[1:-1, 1:-1] & free[1 + dx:X + 1 + dx, 1 + dy:Y + 1 + dy]
        if dx and dy and not corner_cutting:
            ok &= free[1 + dx:X + 1 + dx, 1:-1] & free[1:-1, 1 + dy:Y + 1 + dy]
        out[:, :, a] = ok
    return out


def neighbour_ids(blocked: np.ndarray, corner_cutting: bool) -> np.ndarray:
    """Int64 ``(X, Y, 8)``: the flat id ``x * Y + y`` of the cell each action leads to, -1 where
    :func:`legal_move_table` says the move is illegal (the form numba kernels index)."""
    legal = legal_move_table(blocked, corner_cutting)
    X, Y = legal.shape[:2]
    xs, ys = np.meshgrid(np.arange(X), np.arange(Y), indexing="ij")
    out = np.full((X, Y, 8), -1, dtype=np.int64)
    for a, (dx, dy) in enumerate(MOVES):
        out[:, :, a] = np.where(legal[:, :, a], (xs + dx) * Y + (ys + dy), -1)
    return out


def step_cost(a: Cell, b: Cell) -> float:
    """Euclidean length of one move (1 straight, sqrt 2 diagonal)."""
    return SQRT2 if a[0] != b[0] and a[1] != b[1] else 1.0


def action_mask(blocked: np.ndarray, cell: Cell, corner_cutting: bool) -> np.ndarray:
    """Bool mask over the eight actions: which are legal from ``cell``."""
    return np.array(
        [is_legal_move(blocked, cell, (cell[0] + dx, cell[1] + dy), corner_cutting) for dx, dy in MOVES]
    )


def octile(a: Cell, b: Cell) -> float:
    """Octile distance: the 8-connected shortest length on an empty grid (admissible A* heuristic)."""
    dx, dy = abs(a[0] - b[0]), abs(a[1] - b[1])
    return max(dx, dy) + (SQRT2 - 1.0) * min(dx, dy)
