"""Random Euclidean TSPPD instances of the literature, as spot distance matrices (TSPLIB's EUC_2D
rounding: :func:`lavp_bench.sets.tsplib.euc_2d`).

The test instances of the TSPPD branch-and-cut literature (e.g. Dumitrescu, Ropke, Cordeau and
Laporte, Math. Prog. 2010): ``N`` requests, ``2N+1`` points drawn uniformly on a square (the
depot first, then the pick-ups, then the drop-offs), costs TSPLIB EUC_2D (the nearest integer of
the Euclidean distance), a closed tour from the depot. In the spot convention the start is the
depot and the end a copy of it, so an arc into the end costs the way back to the depot.
"""

from __future__ import annotations

import numpy as np

from lavp_bench.sets.tsplib import euc_2d

__all__ = ["draw_euclidean_points", "euclidean_matrix", "draw_euclidean"]


def draw_euclidean_points(n_users: int, seed: int, *, size: float = 1000.0) -> np.ndarray:
    """``(2N+1, 2)`` points uniform on ``[0, size]^2``: depot, P_1..P_N, D_1..D_N."""
    if n_users < 0:
        raise ValueError(f"n_users must be >= 0, got {n_users}")
    return np.random.default_rng(seed).uniform(0.0, size, (2 * n_users + 1, 2))


def euclidean_matrix(points: np.ndarray) -> np.ndarray:
    """The ``(2N+2, 2N+2)`` spot matrix of depot/pick-up/drop-off points (depot first): TSPLIB
    ``nint`` of the Euclidean distance, the end spot a copy of the depot."""
    return euc_2d(np.vstack([points, points[:1]]))


def draw_euclidean(n_users: int, seed: int, *, size: float = 1000.0) -> np.ndarray:
    """The spot matrix of a random Euclidean TSPPD instance; deterministic per ``seed``."""
    return euclidean_matrix(draw_euclidean_points(n_users, seed, size=size))
