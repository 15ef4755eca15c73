"""The root LP of the TSPPD branch-and-cut on large instances: a cut-and-price loop in HiGHS.

Why not SCIP's own root: at N=100 the model has ~40k arcs; SCIP's dual simplex ran at ~800
iterations a second over them, its cut selector kept ~35 of the ~400 rows offered a round, and
adding each row through pyscipopt cost ~1.3 ms, so 60 s gave ~30 rounds and a root still far from
converged (``results/exact/bound_n100.md``). Here the LP holds only a core of the arcs (the
cheapest ones around each spot and a start tour's), every violated row a round is added in one
batch, and arcs are priced in from the duals when their reduced cost is negative.

The bound is a Lagrangian one, sound whatever the LP's state or tolerances: for row duals ``y``
of the right signs (``>=`` rows ``y >= 0``, ``<=`` rows ``y <= 0``, the degree equations free)
and any feasible path ``x`` (binary, each row valid for it),
``c x >= c x - y (A x - b) = b y + (c - A^T y) x >= b y + sum_a min(0, c_a - A_a^T y)``, the sum over
**every** usable arc, in the core or not (``0 <= x_a <= 1``). HiGHS's duals are clipped to those
signs first; at an optimum of the LP over all arcs the value equals the LP bound. The caller
subtracts the float safety margin (:func:`lavp_bench.algorithms.branch_cut._certify`).
"""

from __future__ import annotations

import importlib.util
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

#: Row format of the separation (:func:`._separation.cut_rows`): arcs (unit coefficients), lhs, rhs, kind.
Row = tuple[np.ndarray, "float | None", "float | None", int]

#: Arcs with a reduced cost below this (objective units, relative to the mean arc cost) are priced in.
PRICE_EPS = 1e-7


@dataclass
class RootLP:
    """What the loop leaves: ``raw`` the best Lagrangian bound (uncertified) and ``reduced`` the
    reduced costs ``c - A^T y`` over every arc behind it, ``lp`` the last LP
    value over the core, ``x`` the last LP point over all arcs, ``rows`` the cuts in the final LP
    (the degree equations not included), ``binding`` which of them had a nonzero dual at the last
    LP, ``converged`` whether no cut was violated and no arc priced in at the end, and the loop's
    counters and seconds (``profile``), ``trace`` its ``(seconds, raw)`` points."""

    raw: float
    reduced: np.ndarray
    lp: float
    x: np.ndarray
    rows: list[Row]
    binding: np.ndarray
    converged: bool
    rounds: int
    core: int
    profile: dict = field(default_factory=dict)
    trace: list[tuple[float, float]] = field(default_factory=list)


def available() -> bool:
    """Whether HiGHS's Python package (``highspy``, in the ``mip`` extra) is installed; without it the
    branch-and-cut keeps SCIP's own root."""
    return importlib.util.find_spec("highspy") is not None


def initial_core(cost: np.ndarray, tail: np.ndarray, head: np.ndarray, nv: int, k: int,
                 seq: np.ndarray, arc_id: np.ndarray) -> np.ndarray:
    """The arcs the LP starts with: each spot's ``k`` cheapest out- and in-arcs and the arcs of the
    start tour ``seq`` (so the LP is feasible: every row is valid for that tour)."""
    keep = np.zeros(len(cost), np.bool_)
    for ends in (tail, head):
        order = np.lexsort((cost, ends))  # by spot, then by cost
        first = np.searchsorted(ends[order], np.arange(nv))
        rank = np.arange(len(order)) - first[ends[order]]
        keep[order[rank < k]] = True
    tour = arc_id[seq[:-1], seq[1:]]
    keep[tour[tour >= 0]] = True
    return np.flatnonzero(keep)


def lagrangian(cost: np.ndarray, tail: np.ndarray, head: np.ndarray, nv: int, y_out: np.ndarray,
               y_in: np.ndarray, rows: list[Row], y_rows: np.ndarray) -> tuple[float, np.ndarray]:
    """``(b y + sum_a min(0, rc_a), rc)`` for the degree duals ``y_out`` (spots ``0..V-2``) and
    ``y_in`` (spots ``1..V-1``) and the cut duals ``y_rows`` (clipped here to their rows' signs),
    ``rc = c - A^T y`` over every arc (module docstring)."""
    yo = np.zeros(nv)
    yi = np.zeros(nv)
    yo[:nv - 1] = y_out
    yi[1:] = y_in
    aty = yo[tail] + yi[head]
    by = float(y_out.sum() + y_in.sum())
    for (arcs, lo, hi, _), y in zip(rows, y_rows):
        y = max(y, 0.0) if lo is not None else min(y, 0.0)
        side = lo if lo is not None else hi  # a row has a lower or an upper side
        if y != 0.0 and side is not None:
            aty[arcs] += y
            by += y * side
    rc = cost - aty
    return by + float(np.minimum(rc, 0.0).sum()), rc


def cut_and_price(cost: np.ndarray, tail: np.ndarray, head: np.ndarray, nv: int, core: np.ndarray,
                  separate: Callable[[np.ndarray], list[Row]], time_limit: float, *,
                  on_point: Callable[[np.ndarray, float], None] | None = None, max_cols: int | None = None,
                  seed: int = 0) -> RootLP:
    """The root loop: solve the LP over ``core``, price every arc, separate the point
    (``separate(x)`` returns the violated rows to add, ``x`` over all arcs), until neither adds
    anything or ``time_limit`` seconds pass. ``on_point(x, raw_bound)`` is called after every LP
    (the caller's rounding heuristic and trace). Model: out-degree 1 for spots ``0..V-2``,
    in-degree 1 for ``1..V-1``, ``0 <= x <= 1``."""
    import highspy

    t0 = time.perf_counter()
    n_arcs = len(cost)
    max_cols = 2 * nv if max_cols is None else max_cols
    price_eps = PRICE_EPS * max(1.0, float(np.abs(cost).mean()))
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.setOptionValue("threads", 1)
    h.setOptionValue("random_seed", int(seed) % 2_147_483_647)
    inf = highspy.kHighsInf
    ones = np.ones(2 * nv - 2)
    h.addRows(2 * nv - 2, ones, ones, 0, np.zeros(2 * nv - 2, np.int32), np.empty(0, np.int32), np.empty(0))
    col_of = np.full(n_arcs, -1, np.int64)
    cols: list[int] = []
    rows: list[Row] = []
    prof = {"lp_s": 0.0, "separation_s": 0.0, "pricing_s": 0.0, "rows_s": 0.0, "lps": 0, "cols_priced": 0,
            "rows_added": 0}

    def add_cols(arcs: np.ndarray) -> None:
        t = time.perf_counter()
        base = len(cols)
        col_of[arcs] = base + np.arange(len(arcs))
        cols.extend(int(a) for a in arcs)
        pos = np.full(n_arcs, -1, np.int64)
        pos[arcs] = np.arange(len(arcs))
        entries: list[list[int]] = [[int(tail[a]), nv - 2 + int(head[a])] for a in arcs]  # out row, in row
        for r, (ra, _, _, _) in enumerate(rows):
            for k in pos[ra][pos[ra] >= 0]:
                entries[k].append(2 * nv - 2 + r)
        starts = np.cumsum([0] + [len(e) for e in entries[:-1]]).astype(np.int32)
        idx = np.array([i for e in entries for i in e], np.int32)
        h.addCols(len(arcs), cost[arcs], np.zeros(len(arcs)), np.ones(len(arcs)), len(idx), starts, idx,
                  np.ones(len(idx)))
        prof["cols_priced"] += len(arcs) if base else 0
        prof["rows_s"] += time.perf_counter() - t

    def add_rows(new: list[Row]) -> None:
        t = time.perf_counter()
        lo = np.array([-inf if r[1] is None else r[1] for r in new])
        hi = np.array([inf if r[2] is None else r[2] for r in new])
        parts = [col_of[r[0]] for r in new]
        parts = [p[p >= 0] for p in parts]
        starts = np.cumsum([0] + [len(p) for p in parts[:-1]]).astype(np.int32)
        idx = np.concatenate(parts).astype(np.int32) if parts else np.empty(0, np.int32)
        h.addRows(len(new), lo, hi, len(idx), starts, idx, np.ones(len(idx)))
        rows.extend(new)
        prof["rows_added"] += len(new)
        prof["rows_s"] += time.perf_counter() - t

    add_cols(np.asarray(core, np.int64))
    best = -math.inf
    best_rc = np.zeros(n_arcs)
    lp = -math.inf
    x = np.zeros(n_arcs)
    converged = False
    rounds = 0
    y_rows = np.zeros(0)
    trace: list[tuple[float, float]] = []
    while True:
        left = time_limit - (time.perf_counter() - t0)
        if left <= 0:
            break
        h.setOptionValue("time_limit", max(left, 1e-3))
        t = time.perf_counter()
        h.run()
        prof["lp_s"] += time.perf_counter() - t
        prof["lps"] += 1
        sol = h.getSolution()
        if not sol.dual_valid or not sol.value_valid:
            break
        rounds += 1
        t = time.perf_counter()
        rd = np.asarray(sol.row_dual)
        y_rows = rd[2 * nv - 2:]
        raw, rc = lagrangian(cost, tail, head, nv, rd[:nv - 1], rd[nv - 1:2 * nv - 2], rows, y_rows)
        if raw > best:
            best, best_rc = raw, rc
        x = np.zeros(n_arcs)
        x[cols] = np.asarray(sol.col_value)
        lp = float(h.getInfo().objective_function_value)
        neg = np.flatnonzero((rc < -price_eps) & (col_of < 0))
        neg = neg[np.argsort(rc[neg])[:max_cols]]
        prof["pricing_s"] += time.perf_counter() - t
        trace.append((time.perf_counter() - t0, best))
        if on_point is not None:
            on_point(x, best)
        if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
            break  # the time limit stopped the LP: its duals gave a bound, its point is not optimal
        t = time.perf_counter()
        timed_out = t - t0 >= time_limit
        new = [] if timed_out else separate(x)
        prof["separation_s"] += time.perf_counter() - t
        if len(neg):
            add_cols(neg)
        if new:
            add_rows(new)
        if not len(neg) and not new:
            converged = not timed_out
            break
    prof["seconds"] = time.perf_counter() - t0
    binding = np.zeros(len(rows), np.bool_)
    binding[:len(y_rows)] = np.abs(y_rows) > 1e-9
    return RootLP(best, best_rc, lp, x, rows, binding, converged, rounds, len(cols), prof, trace)
