"""The exact reference solver: exact path layer + exact sequencing (DESIGN section 2).

By the triangle inequality of shortest-path distances, the optimum of the grid problem equals the
optimum of the pickup-and-delivery TSP on the exact spot-to-spot distance matrix. So this solver
runs :func:`lavp_bench.algorithms.paths.shortest_paths` (Dijkstra or A*), sequences its matrix exactly
and returns the concatenated shortest walks along the sequence, with a proof of optimality
(``bound`` = its distance) or, when a time limit stops the proof, a certified lower bound.

Sequencing methods (option ``method``):

- ``dp``: :func:`lavp_bench.algorithms.sequencing.solve_sequence_dp` over ``3^N`` states; always
  proves, cannot be interrupted (it ignores ``time_limit``; the harness enforces it). Rough cost
  on the project's 2-core box: N=12 ~1 s, N=14 ~8 s, N=15 ~30 s and ~1 GB.
- ``bounded-dp``: :func:`lavp_bench.algorithms.bounded_dp.solve_sequence_bounded`, the same
  recursion over only the labels whose cost plus an admissible completion bound stays within a
  heuristic tour's cost; exact and proven, capacity included. Grubhub N=11-15 and 40x40 grids
  N=13-14 take 0.2-0.8 s where the DP takes 1-30 s (``results/exact`` section 4); Euclidean N=20
  2-4 s, N=22 9-19 s: its reach ends where its bounds weaken. Given up (``incomplete``) beyond
  :data:`BOUNDED_MAX_GENERATED` labels.
- ``branch-and-cut``: :func:`lavp_bench.algorithms.branch_cut.solve_branch_and_cut` (SCIP with
  separated subtour and precedence cuts). Stops at the time limit with its best tour and a
  certified lower bound: status ``ok``, ``proven_optimal=False``, ``bound`` set.
- ``auto`` (default): the bounded DP first for ``1 <= N <= bounded_users`` (25; N=1 too, so the
  one-user warm-up instance loads its numba kernels), within a label budget
  (:func:`bounded_budget`: a quarter of the DP's time within the DP's range, so an attempt
  that gives up costs at most ~1.25x the DP; above it a tenth of the time left, three quarters under binding
  seats (:func:`bounded_seconds`), and at most :data:`BOUNDED_MAX_GENERATED` labels; above it, too, not at all when its root bound lies over
  :data:`BOUNDED_MAX_ROOT_GAP` below its heuristic tour, seats unless they bind). Above the DP's
  range (``reduced_users``) without binding seats that attempt is a quick one
  (:data:`QUICK_BOUNDED_LABELS`, :data:`QUICK_ROOT_GAP`); then auto solves the root LP (HiGHS,
  :data:`ROOT_LP_SHARE` of the time) and runs the bounded DP again with its reduced costs as a
  second bound set (:func:`lavp_bench.algorithms.branch_cut.root_reduced_costs`) within
  :data:`BOUNDED_REDUCED_SHARE` of the time left, first at thresholds below its tour, which leave a
  certified bound where it cannot prove. If it gives up: the DP within its range
  (no race: the bounds were weak), else branch-and-cut with the time left, whose reported bound is
  at least the bounded DP's (and proves, if its tour reaches it). Without the bounded DP (``bounded_users=0``, ``dtype=float32``,
  or above ``bounded_users``): the DP up to ``dp_users`` users (N=11: ~0.5 s); above that and up
  to ``race_users`` a race: branch-and-cut gets :data:`RACE_SHARE` of the DP's estimated time
  (:func:`dp_time_estimate`, a DP on a 3-user-smaller sub-instance scaled up, ~4 % of the DP),
  and the DP runs only when it has not proven by then, so a lost race costs about 1.85x the DP
  (1.6-2.1x measured on loaded 40x40 grids at N=13-14, the estimate drifting with the load);
  branch-and-cut alone beyond ``race_users``.
- Without pyscipopt (``pip install 'lavp-bench[mip]'``) there is no branch-and-cut: ``auto`` runs
  the DP alone (up to its reach; above it the run is ``skipped`` with the install command), and
  ``method=branch-and-cut`` is ``skipped`` with it.
- An instance with a ``capacity`` (seats) takes the same methods, each honouring it: the bounded
  DP and the DP prune over-capacity states; branch-and-cut drops the arcs an overload needs, rejects
  overloaded integral tours and separates tournament and rounded capacity cuts
  (:mod:`lavp_bench.algorithms._capacity`); its warm start (``warm_start``, OR-Tools without seats)
  is not used there. At one seat above the DP's range ``auto`` skips the bounded DP for
  branch-and-cut (:data:`ONE_SEAT_BC_USERS`).

``max_users`` caps every method (above it the run is ``skipped``); left unset it is 15 for
``method=dp`` (the DP's memory: 3^16 states need ~3 GB) and unlimited otherwise. Every run's
``stats`` has ``method``, ``nodes``, ``gap`` (relative, 0 when proven) and ``trace``: the anytime
curve ``[[seconds since the sequencing began, incumbent or None, bound or None], ...]``.

It applies to grid and cost-matrix instances alike: sequencing is always on the path layer's
matrix (``shortest_paths(instance).dist``: the closure of a cost matrix, or the raw matrix where
an instance's semantics say so), and walks are the path layer's. Should the returned walk come
out strictly shorter than the sequence's cost (it ends the route early, see
:func:`walk_for_sequence`), the sequence was not optimal for the walk problem and the proof is
dropped; with an exact path layer that cannot happen for an optimal sequence. The bound stays:
on a shortest-path metric the sequence optimum is the walk optimum.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from lavp_bench.algorithms.bounded_dp import LabelBudgetExceeded, ReducedCosts, solve_sequence_bounded
from lavp_bench.algorithms.paths import PathLayer, shortest_paths, stops_for_sequence, walk_for_sequence
from lavp_bench.algorithms.sequencing import (
    DEFAULT_MAX_USERS,
    dp_memory_bytes,
    dp_rounding_slack,
    dp_value_dtype,
    is_valid_sequence,
    seats_bind,
    sequence_cost,
    solve_sequence_dp,
)
from lavp_bench.model.instance import Instance, parse_instance
from lavp_bench.model.solver import Solver, SolverOutput, module_available, parse_spec

__all__ = ["ExactSolver", "ExactOptions", "walk_for_sequence", "stops_for_sequence", "solve_by_sequence", "routing_warm_start", "in_arc_bound",
           "dp_time_estimate", "bounded_budget", "bounded_seconds", "AUTO_DP_USERS", "AUTO_RACE_USERS", "AUTO_BOUNDED_USERS", "RACE_SHARE",
           "BOUNDED_SHARE", "BOUNDED_TIME_SHARE", "BOUNDED_REDUCED_SHARE", "REDUCED_COSTS_USERS", "QUICK_BOUNDED_LABELS",
           "QUICK_ROOT_GAP", "BOUNDED_SEATS_SHARE", "BOUNDED_MAX_GENERATED", "BOUNDED_MAX_ROOT_GAP", "BOUNDED_GAP_USERS",
           "ONE_SEAT_BC_USERS", "METHODS"]


def solve_by_sequence(instance: Instance, *, time_limit: float | None, option_limit: float | None,
                      sequence: Callable[[np.ndarray, float | None], tuple[list[int], dict[str, Any]]],
                      broken: str) -> SolverOutput:
    """The shared body of the spot-matrix heuristics (VROOM, PyVRP, lns): the path layer's matrix, a
    spot sequence from ``sequence(dist, seconds)`` within the tighter of ``option_limit`` and the
    harness's ``time_limit`` (its ``ValueError`` an ``incomplete`` run), checked for precedence
    (``broken`` says why not), then walked back along exact paths with its stops."""
    n = instance.n_users
    t0 = time.perf_counter()
    layer = shortest_paths(instance)
    t1 = time.perf_counter()
    limits = [v for v in (option_limit or None, None if time_limit is None else time_limit - (t1 - t0))
              if v is not None]
    limit = max(0.01, min(limits)) if limits else None
    stats: dict[str, Any] = {"path_method": layer.method, "time_limit_s": limit}
    if n == 0:
        seq = [0, 1]
    else:
        try:
            seq, found = sequence(layer.dist, limit)
        except ValueError as e:
            return SolverOutput(None, "incomplete", str(e), prep_s=t1 - t0, solve_s=time.perf_counter() - t1,
                                stats=stats)
        stats.update(found)
    t2 = time.perf_counter()
    if not is_valid_sequence(seq, n):
        return SolverOutput(None, "incomplete", f"{broken}: {seq}", prep_s=t1 - t0, solve_s=t2 - t1, stats=stats)
    cost = sequence_cost(layer.dist, seq)
    stats["sequence"] = seq
    if not np.isfinite(cost):
        return SolverOutput(None, "incomplete", "no tour avoids the unusable (infinite) arcs", prep_s=t1 - t0,
                            solve_s=t2 - t1, stats=stats)
    walk, distance, _ = walk_for_sequence(instance, layer, seq, cost)
    return SolverOutput(walk, prep_s=t1 - t0, solve_s=t2 - t1, claimed_distance=distance, stats=stats,
                        stops=stops_for_sequence(instance, layer, seq))


def _physical_memory() -> int | None:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):  # not on every platform
        return None


METHODS = ("auto", "dp", "bounded-dp", "branch-and-cut")
#: ``method=auto`` tries the bounded DP first up to this N (``bounded_users``; 0: never).
AUTO_BOUNDED_USERS = 25
#: Within the plain DP's range, the bounded DP's label budget is this share of the plain DP's time
#: (:func:`bounded_budget`), so a bounded attempt that gives up costs at most about that much extra.
BOUNDED_SHARE = 0.25
#: ... above the DP's range (no binding seats) without the root LP (HiGHS not installed), its time
#: limit is this share of the time left (:func:`bounded_seconds`), as before the LP (measured at
#: ``3a41a5b``): where it proves it is quick (Euclidean N=20-23 in 0.6-2.9 s at 60 s; Dumitrescu
#: N=20 in 0.4-0.9 s), and where it gives up
#: (Euclidean N=24-25) a quarter of the minute took that time from branch-and-cut for nothing
#: (certified gaps 2.0-5.9 % after 60 s, against 1.5-5.6 % with a tenth; run to run noise ~0.5 %).
BOUNDED_TIME_SHARE = 0.1
#: ... with the root LP's reduced costs (above the DP's range, no binding seats, where SCIP and HiGHS
#: are installed): their second bound set proves where the matrix's alone gave up (Dumitrescu
#: prob20e, prob25b, c and e, Euclidean N=24-25 draws), in 2-18 s (results/exact/README.md section 5c).
BOUNDED_REDUCED_SHARE = 0.5
#: The root LP for those reduced costs (:func:`lavp_bench.algorithms.branch_cut.root_reduced_costs`)
#: gets this share of the time left, at most :data:`ROOT_LP_SECONDS` (it converged in 0.2-2.8 s at
#: N=20-25; unconverged, its bound still holds).
ROOT_LP_SHARE = 0.1
ROOT_LP_SECONDS = 10.0
#: ... above this N (``reduced_users``; within the plain DP's range its quick tables suffice).
REDUCED_COSTS_USERS = DEFAULT_MAX_USERS
#: Before the root LP, a plain bounded DP within this many labels and this root gap: the easy cases
#: need no LP (Dumitrescu prob20a-d, Euclidean N=20 seed 0: root gaps 9.2-13.4 %, 0.4-3.4 M labels,
#: 0.4-0.9 s), and where it gives up it has cost about a second (its tour and tables).
QUICK_BOUNDED_LABELS = 5_000_000
QUICK_ROOT_GAP = 0.14
#: ... above the DP's range under binding seats, the share of the time left: there branch-and-cut's
#: capacity cuts are weak (Euclidean N=15-20, K=2-4: unproven after 60 s at gaps of 5.7-14.4 %,
#: results/seats/exact_bc.md) while the seat-aware bounded DP proves (every Euclidean and city
#: instance at N=20, K=2-4, alone in 1.3-13 s). With half of `bench seats`' 30 s it left Paris N=20
#: (no corner cutting) at two seats unproven, which took it 12-13 s alone.
BOUNDED_SEATS_SHARE = 0.75
#: Labels the bounded DP may generate at most above the plain DP's range, where its memory is the
#: labels it keeps (~5 % of these) and its tables: Euclidean N=25 seed 1 generated 223 M and kept
#: 10 M at a peak of 1.9 GB, 1.4 GB of it tables (the project's 2-core box, where it generates
#: ~8 M labels a second at two seats, ~17 M without). At 300 M this budget, not the clock, stopped
#: that draw's attempt within 60 s (407 M labels from the short search's start tour).
BOUNDED_MAX_GENERATED = 600_000_000
#: Above the plain DP's range ``auto`` skips the bounded DP when its root bound lies more than this
#: share below the heuristic tour (:class:`~lavp_bench.algorithms.bounded_dp.BoundsTooWeak`):
#: on Dumitrescu and Euclidean N=15-25 every instance it proved within 20 M labels had a gap of at
#: most 16.1 %, and it gave up on every one of 20 % or more (N=20-25), so there branch-and-cut keeps
#: the time an attempt takes (results/exact/README.md section 5b). Not under binding
#: seats: there it proved Euclidean N=20 draws from root gaps of 22-24 % (results/seats).
BOUNDED_MAX_ROOT_GAP = 0.2
#: ... above this N: within the DP's range a failed attempt costs at most a quarter of the DP's time.
BOUNDED_GAP_USERS = DEFAULT_MAX_USERS
#: At one seat (``capacity=1``) above this N ``auto`` goes straight to branch-and-cut: each user
#: then rides straight from pick-up to drop-off, so the problem is an asymmetric TSP over the
#: users, whose LP with subtour cuts is near-tight (Euclidean N=20-40: proven at the root or in
#: 2-3 nodes, 0.1-0.9 s), while the bounded DP's one-seat root bound lies 8-13 % below its tour (N=20: 9-15 s).
ONE_SEAT_BC_USERS = DEFAULT_MAX_USERS
#: Labels the bounded DP generates in the time the plain DP spends on one of its ``N^2 3^N`` steps
#: (measured: ~6.6 M/s against ~100 M/s on the project's box).
_BOUNDED_RATE_RATIO = 1 / 15
#: ``method=auto`` runs the DP up to this N, branch-and-cut above (the rough crossover, module docstring).
AUTO_DP_USERS = 11
#: Share of the DP's estimated time branch-and-cut gets in the race (a lost race costs about
#: ``1 + RACE_SHARE`` times the DP, plus the estimate's ~4 %, as far as the estimate holds).
RACE_SHARE = 0.8
#: ``method=auto`` races branch-and-cut against the DP's estimated time up to this N (the DP's own range).
AUTO_RACE_USERS = DEFAULT_MAX_USERS
#: Share of the time limit kept back from branch-and-cut for the walk and the hand-over (at least 0.2 s).
_RESERVE = 0.05


@dataclass
class ExactOptions:
    method: Literal["auto", "dp", "bounded-dp", "branch-and-cut"] = field(default="auto", metadata={
        "help": "sequencing: dp (3^N states), bounded-dp (only the states a heuristic tour cannot beat), "
                "branch-and-cut (SCIP; best tour + certified bound at the time limit) or auto (bounded-dp "
                "up to bounded_users within a label budget, then as without it: dp up to dp_users, up to "
                "race_users branch-and-cut within the DP's estimated time, then the DP; branch-and-cut above)"})
    dp_users: int = field(default=AUTO_DP_USERS, metadata={
        "help": "method=auto: the DP up to this N, branch-and-cut above"})
    race_users: int = field(default=AUTO_RACE_USERS, metadata={
        "help": "method=auto: above dp_users and up to this N, branch-and-cut gets the DP's estimated "
                "time, then the DP runs if it has not proven"})
    bounded_users: int = field(default=AUTO_BOUNDED_USERS, metadata={
        "help": "method=auto: try the bounded DP first up to this N (its label budget: a quarter of the "
                "DP's time within the DP's range; if it runs out, the DP, else branch-and-cut); 0: never"})
    reduced_users: int = field(default=REDUCED_COSTS_USERS, metadata={
        "help": "method=auto: above this N (no binding seats) the bounded DP also bounds by the root LP's "
                "reduced costs (above 15 after a quick attempt without them)"})
    max_users: int | None = field(default=None, metadata={
        "help": "largest N exact runs on (above it the run is skipped); none: 15 for method=dp "
                "(3^N states; N=15 ~30 s, ~1 GB), unlimited otherwise"})
    time_limit: float | None = field(default=None, metadata={
        "help": "sequencing seconds: auto's bounded DP and then branch-and-cut share them (none: the "
                "harness's time limit, less a small reserve; neither: run to proof)"})
    warm_start: float = field(default=0.0, metadata={
        "help": "seconds of OR-Tools routing whose tour warm-starts branch-and-cut (0: off; its own "
                "insertion + local search tour was better at N=50)"})
    cuts: bool = field(default=True, metadata={
        "help": "branch-and-cut: separate fractional subtour/precedence cuts (false: only the cuts "
                "integral solutions need, the plain MIP)"})
    paths: Literal["auto", "dijkstra", "astar"] = field(default="auto", metadata={
        "help": "path layer search (grid instances); all give the same distances"})
    dtype: Literal["auto", "float64", "float32"] = field(default="auto", metadata={
        "help": "DP value type: auto = float64 up to N=15; float32 saves memory but drops the proof "
                "(rounding may misorder near-ties; the bound then allows for it)"})

    def __post_init__(self) -> None:
        for name in ("max_users", "dp_users", "race_users", "bounded_users", "reduced_users"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 0):
                raise ValueError(f"{name} must be a non-negative integer, got {v!r}")
        for name in ("time_limit", "warm_start"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not v >= 0):
                raise ValueError(f"{name} must be a non-negative number of seconds, got {v!r}")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.paths not in ("auto", "dijkstra", "astar"):
            raise ValueError(f"paths must be auto, dijkstra or astar, got {self.paths!r}")
        if self.dtype not in ("auto", "float64", "float32"):
            raise ValueError(f"dtype must be auto, float64 or float32, got {self.dtype!r}")

    def method_for(self, n_users: int) -> str:
        """The sequencing method for ``n_users`` users after the bounded DP (auto: see
        :meth:`tries_bounded`): ``dp``, ``bounded-dp``, ``branch-and-cut`` or (auto) ``race``."""
        if self.method != "auto":
            return self.method
        if n_users <= self.dp_users:
            return "dp"
        return "race" if n_users <= self.race_users else "branch-and-cut"

    def tries_bounded(self, n_users: int) -> bool:
        """auto: whether the bounded DP runs first (within its label budget) on ``n_users`` users; not
        with ``dtype=float32`` (a request for the plain DP's smaller memory)."""
        return self.method == "auto" and 1 <= n_users <= self.bounded_users and self.dtype != "float32"


def _size(nbytes: int) -> str:
    return next(f"{nbytes / 2**e:.3g} {unit}" for e, unit in ((30, "GiB"), (20, "MiB"), (10, "KiB"), (0, "B"))
                if nbytes >= 2**e or e == 0)


class ExactSolver(Solver):
    """Exact path layer (Dijkstra/A*) + exact sequencing (DP over ``3^N`` states or branch-and-cut);
    proven optimal, or best tour + certified lower bound at a time limit."""

    name = "exact"
    description = ("exact shortest paths + DP (3^N states) or branch-and-cut; proven optimal, or a "
                   "certified bound at the time limit")
    deterministic = True  # up to how far a time-limited branch-and-cut gets
    needs_grid = False
    seats = True  # the DP prunes over-capacity states, branch-and-cut has capacity cuts
    reference = True
    Options = ExactOptions
    #: the bounded DP with one bound set, then with the root LP's reduced costs (two sets, the LP's kernels)
    warmup = ("", "reduced_users=0")
    regression_specs = ("",)
    colour = "#000000"
    marks_optimum = True
    # branch-and-cut's SCIP (algorithms.branch_cut, imported by _solve_bc); without it, the DP only
    optional = {"pyscipopt": f"branch-and-cut (method=branch-and-cut; method=auto above {AUTO_DP_USERS} users)"}
    extras = {"pyscipopt": "mip"}

    @classmethod
    def label(cls, params: str) -> str:
        """``exact``, ``exact dp``, ``exact branch-and-cut (no cuts) 60 s`` (with ``method=``)."""
        if "method=" not in params:
            return super().label(params)
        o = cls.options_of(params)
        rest = ",".join(p for p in params.split(",") if p and not p.startswith(("method=", "time_limit=", "cuts=")))
        return (f"exact {o.method}" + ("" if o.cuts else " (no cuts)")
                + (f" {o.time_limit:g} s" if o.time_limit is not None else "") + (f" ({rest})" if rest else ""))

    def _method(self, instance: Instance) -> str:
        """``dp``, ``race`` or ``branch-and-cut`` for ``instance``: the DP for ``auto`` where SCIP is
        not installed."""
        if self.options.method == "auto" and not module_available("pyscipopt"):
            return "dp"
        return self.options.method_for(instance.n_users)

    def _too_big(self, instance: Instance) -> str | None:
        o, n = self.options, instance.n_users
        method = "bounded-dp" if o.method == "bounded-dp" else self._method(instance)
        if method == "branch-and-cut" and not module_available("pyscipopt"):
            return f"exact method=branch-and-cut needs pyscipopt (not installed): {self.install_hint(['pyscipopt'])}"
        cap = o.max_users if o.max_users is not None else (DEFAULT_MAX_USERS if method == "dp" else None)
        mem = dp_memory_bytes(n, o.dtype)
        if cap is not None and n > cap and o.method == "auto" and not module_available("pyscipopt"):
            return (f"N={n} exceeds the DP's reach (max_users={cap}), and branch-and-cut above it needs "
                    f"pyscipopt (not installed): {self.install_hint(['pyscipopt'])}")
        if cap is not None and n > cap:
            return (f"N={n} exceeds exact max_users={cap} (DP needs ~{_size(mem)} / 3^{n} = {3 ** n:.3g} "
                    "states); use ortools or method=branch-and-cut")
        ram = _physical_memory()
        if method == "dp" and ram is not None and mem > 0.75 * ram:  # a raised max_users must not take the machine down
            return (f"N={n}: the DP needs ~{_size(mem)} ({3 ** n:,} states), more than 3/4 of this machine's "
                    f"{ram / 2**30:.1f} GiB; use ortools or method=branch-and-cut")
        return None

    def skip(self, instance: Instance) -> str | None:
        return self._too_big(instance) or super().skip(instance)

    def solve(self, instance: Instance, *, seed: int, time_limit: float | None = None) -> SolverOutput:
        too_big = self._too_big(instance)
        if too_big:
            return SolverOutput(None, "skipped", too_big)
        t0 = time.perf_counter()
        layer = shortest_paths(instance, self.options.paths)
        t1 = time.perf_counter()
        o, n = self.options, instance.n_users
        if o.method == "bounded-dp":
            try:
                return self._solve_bounded(instance, layer, t0, t1, seed, BOUNDED_MAX_GENERATED)
            except LabelBudgetExceeded as e:
                return SolverOutput(None, "incomplete", str(e), prep_s=t1 - t0, solve_s=time.perf_counter() - t1)
        tried: dict[str, Any] | None = None
        start: list[int] | None = None  # the bounded DP's tour, where it gave up
        floor = -math.inf  # and the lower bound it proved (its root's or a threshold's)
        # auto: the bounded DP first, within a label budget (capacity included)
        one_seat = instance.capacity == 1 and n > ONE_SEAT_BC_USERS and self._method(instance) != "dp"
        if o.tries_bounded(n) and not one_seat:
            seats = seats_bind(instance.capacity, n)
            # with reduced costs above the DP's range: a quick plain attempt first (the easy cases
            # need no LP), then the LP's
            stages = ((["quick"] if n > DEFAULT_MAX_USERS else []) + ["reduced"] if self._takes_reduced(instance)
                      else ["plain"])
            for stage in stages:
                now = time.perf_counter()
                lefts = [v for v in (None if time_limit is None else time_limit - (now - t0),
                                     None if o.time_limit is None else o.time_limit - (now - t1)) if v is not None]
                left = min(lefts) if lefts else None
                reduced, lp = self._reduced_costs(instance, layer, seed, left) if stage == "reduced" else (None, None)
                if lp is not None and left is not None:
                    left -= lp["seconds"]
                share = (BOUNDED_SEATS_SHARE if seats else BOUNDED_REDUCED_SHARE if reduced is not None
                         else BOUNDED_TIME_SHARE)
                budget = QUICK_BOUNDED_LABELS if stage == "quick" else bounded_budget(n)
                seconds = bounded_seconds(n, left, share)
                gap = (QUICK_ROOT_GAP if stage == "quick" else
                       None if n <= BOUNDED_GAP_USERS or seats else BOUNDED_MAX_ROOT_GAP)
                tb = time.perf_counter()
                try:
                    out = self._solve_bounded(instance, layer, t0, t1, seed, budget, gap, seconds, reduced)
                    if lp is not None:
                        out.stats["root_lp"] = lp
                    if tried is not None:
                        out.stats["bounded"] = tried
                    return out
                except LabelBudgetExceeded as e:
                    tried = {"max_generated": budget, "time_limit_s": seconds, "seconds": time.perf_counter() - tb,
                             "note": str(e), "bound": e.bound, **({"root_lp": lp} if lp is not None else {}),
                             **({"quick": tried} if tried is not None else {})}
                    start = e.tour
                    floor = max(floor, e.bound)
        out = self._solve_after_bounded(instance, layer, t0, t1, seed, time_limit, tried is not None, start, floor)
        if tried is not None:
            out.stats["bounded"] = tried
        return out

    def _solve_after_bounded(self, instance: Instance, layer: PathLayer, t0: float, t1: float, seed: int,
                             time_limit: float | None, gave_up: bool, start: list[int] | None = None,
                             floor: float = -math.inf) -> SolverOutput:
        """The method without (or after) the bounded DP: the DP where it reaches and the bounded DP
        gave up (no race then: weak bounds, and a race would add its share to the DP's time), else
        as :meth:`ExactOptions.method_for` says; branch-and-cut may start from ``start`` (the bounded
        DP's tour, when it is better than its own) and reports at least ``floor`` (the bound the
        bounded DP proved) as its bound."""
        n = instance.n_users
        method = self._method(instance)
        ram = _physical_memory()
        fits = ram is None or dp_memory_bytes(n, self.options.dtype) <= 0.75 * ram
        if gave_up and n <= DEFAULT_MAX_USERS and fits and method != "branch-and-cut":
            method = "dp"
        if method == "race":
            if fits:
                return self._solve_race(instance, layer, t0, t1, seed, time_limit)
            method = "branch-and-cut"  # the DP would not fit: no race
        if method == "dp":
            out = self._solve_dp(instance, layer, t0, t1)
            if self.options.method_for(n) != "dp" and not module_available("pyscipopt"):
                out.message = "; ".join(filter(None, [out.message, "the DP alone: branch-and-cut needs pyscipopt "
                                                      f"(not installed): {self.install_hint(['pyscipopt'])}"]))
            return out
        return self._solve_bc(instance, layer, t0, t1, seed, time_limit, start=start, floor=floor)

    def _takes_reduced(self, instance: Instance) -> bool:
        """auto: whether the bounded DP gets the root LP's reduced costs (above ``reduced_users``
        without binding seats, where SCIP and HiGHS are installed)."""
        n = instance.n_users
        return (n > self.options.reduced_users and not seats_bind(instance.capacity, n)
                and module_available("pyscipopt") and module_available("highspy"))

    def _reduced_costs(self, instance: Instance, layer: PathLayer, seed: int,
                       left: float | None) -> tuple[ReducedCosts | None, dict[str, Any]]:
        """The root LP's reduced costs for the bounded DP (:data:`ROOT_LP_SHARE` of the time
        ``left``, at most :data:`ROOT_LP_SECONDS`) and what it did; None (and why) where no LP was
        solved in time."""
        from lavp_bench.algorithms.branch_cut import root_reduced_costs  # SCIP and HiGHS: the [mip] extra

        t = time.perf_counter()
        limit = ROOT_LP_SECONDS if left is None else max(0.1, min(ROOT_LP_SECONDS, ROOT_LP_SHARE * left))
        try:
            reduced, _, info = root_reduced_costs(layer.dist, instance.n_users, time_limit=limit,
                                                  capacity=instance.capacity, seed=seed)
        except (RuntimeError, ValueError) as e:  # no LP in time, or no sequence of finite cost: without it
            return None, {"note": str(e), "seconds": time.perf_counter() - t}
        return reduced, {**info, "seconds": time.perf_counter() - t, "time_limit_s": limit}

    def _solve_bounded(self, instance: Instance, layer: PathLayer, t0: float, t1: float, seed: int,
                       budget: int, max_root_gap: float | None = None, seconds: float | None = None,
                       reduced: ReducedCosts | None = None) -> SolverOutput:
        """The bounded DP (exact, proven; capacity included) within ``budget`` labels, ``seconds``
        and ``max_root_gap``, with the root LP's ``reduced`` costs where given; raises
        :class:`LabelBudgetExceeded` beyond them."""
        try:
            cost, seq, found = solve_sequence_bounded(layer.dist, instance.n_users, capacity=instance.capacity,
                                                      max_generated=budget, max_root_gap=max_root_gap,
                                                      time_limit=seconds, reduced=reduced, seed=seed)
        except ValueError as e:  # no sequence of finite cost
            return SolverOutput(None, "incomplete", str(e), prep_s=t1 - t0, solve_s=time.perf_counter() - t1)
        return self._proven(instance, layer, t0, t1, seq, cost, {"method": "bounded-dp", **found,
                                                                   "max_generated": budget})

    def _solve_race(self, instance: Instance, layer: PathLayer, t0: float, t1: float, seed: int,
                    time_limit: float | None) -> SolverOutput:
        """Branch-and-cut within the DP's estimated time, then the DP if that did not prove (and
        the harness's limit leaves it the time)."""
        n = instance.n_users
        est = dp_time_estimate(layer.dist, n)
        t_est = time.perf_counter()
        budget = self._budget(time_limit, t_est - t0, t_est - t1)
        bc_limit = RACE_SHARE * est if budget is None else min(RACE_SHARE * est, budget)
        bc = self._solve_bc(instance, layer, t0, t1, seed, time_limit, limit=bc_limit)
        race = {"dp_estimate_s": est, "estimate_s": t_est - t1, "branch_and_cut_s": bc.solve_s}
        if bc.proven_optimal or bc.status != "ok":  # proven, or no sequence of finite cost
            bc.stats["race"] = dict(race, winner="branch-and-cut")
            return bc
        left = None if time_limit is None else time_limit - (time.perf_counter() - t0)
        if left is not None and left < 1.5 * est:  # the DP cannot be stopped: keep the bound instead
            bc.stats["race"] = dict(race, winner=None, note="no time left for the DP")
            return bc
        t2 = time.perf_counter()
        out = self._solve_dp(instance, layer, t0, t2)
        out.prep_s, out.solve_s = t1 - t0, time.perf_counter() - t1  # solve: the race's whole sequencing time
        out.stats["race"] = dict(race, winner="dp", dp_s=time.perf_counter() - t2)
        off = t2 - t1
        out.stats["trace"] = [*bc.stats.get("trace", []), *([off + t, c, b] for t, c, b in out.stats["trace"])]
        return out

    def _solve_dp(self, instance: Instance, layer: PathLayer, t0: float, t1: float) -> SolverOutput:
        n = instance.n_users
        try:
            cost, seq = solve_sequence_dp(layer.dist, n, max(n, DEFAULT_MAX_USERS), dtype=self.options.dtype,
                                          capacity=instance.capacity)
        except ValueError as e:  # only "no finite sequence" can get here: the size was checked above
            return SolverOutput(None, "incomplete", str(e), prep_s=t1 - t0, solve_s=time.perf_counter() - t1)
        return self._proven(instance, layer, t0, t1, seq, cost, {
            "method": "dp", "dp_states": 3 ** n, "dp_dtype": dp_value_dtype(n, self.options.dtype)})

    def _proven(self, instance: Instance, layer: PathLayer, t0: float, t1: float, seq: list[int], cost: float,
                extra: dict[str, Any]) -> SolverOutput:
        """The output of an exact DP's sequence: its walk, the proof (none from a float32 DP: a bound
        that allows for rounding), the stats with ``extra``."""
        n = instance.n_users
        t2 = time.perf_counter()
        walk, distance, trimmed = walk_for_sequence(instance, layer, seq, cost)
        notes = []
        proven, bound = True, cost
        if extra.get("dp_dtype") == "float32":
            slack = dp_rounding_slack(cost, n, "float32")
            proven, bound = False, max(0.0, cost - slack)
            notes.append(f"float32 DP: optimal up to rounding (within {slack:.2e})")
            extra = {**extra, "rounding_slack": slack}
        stats: dict[str, Any] = {
            **extra, "nodes": 0, "gap": 0.0 if proven else (cost - bound) / max(abs(cost), 1e-12),
            "trace": [[t2 - t1, cost, bound]], "sequence": seq,
            "path_method": layer.method, "path_searches": layer.n_searches, "walk_s": time.perf_counter() - t2,
        }
        if trimmed:
            # A walk strictly shorter than the optimal sequence means dist was not a shortest-path
            # metric (cannot happen with paths.shortest_paths): the proof is about sequences only.
            stats["trimmed"] = True
            proven, bound = False, None
            notes.append(f"walk ends the route early ({distance:.6f} < sequence cost {cost:.6f}): the distance "
                         "matrix is not a shortest-path metric, so no proof")
        return SolverOutput(walk, message="; ".join(filter(None, notes)), prep_s=t1 - t0, solve_s=t2 - t1,
                            claimed_distance=distance, bound=bound, proven_optimal=proven, stats=stats,
                            stops=stops_for_sequence(instance, layer, seq))

    def _budget(self, time_limit: float | None, used: float, sequencing: float) -> float | None:
        """Branch-and-cut seconds: the option's less the ``sequencing`` seconds already spent (a bounded
        DP, an estimate), else the harness's limit less what is ``used`` (path layer included) and a reserve."""
        if self.options.time_limit is not None:
            return max(0.1, self.options.time_limit - sequencing)
        if time_limit is None:
            return None
        return max(0.1, time_limit - used - max(0.2, _RESERVE * time_limit))

    def _solve_bc(self, instance: Instance, layer: PathLayer, t0: float, t1: float, seed: int,
                  time_limit: float | None, limit: float | None = None, start: list[int] | None = None,
                  floor: float = -math.inf) -> SolverOutput:
        """Branch-and-cut within the options' or harness's budget, or ``limit`` seconds (the race:
        then its local search before the search scales down with ``limit``, as it is not
        interrupted by the time limit), from the cheaper of OR-Tools' warm start and ``start``; its
        bound at least ``floor`` (one proven before it: then also its proof, where its tour
        reaches it)."""
        n, o = instance.n_users, self.options
        # the harness's budget counts from now (a bounded DP may have run since t1); the race's
        # `limit` from the start of sequencing (its estimate ran since t1)
        since = time.perf_counter() if limit is None else t1
        budget = self._budget(time_limit, since - t0, since - t1) if limit is None else limit
        stats: dict[str, Any] = {}
        warm = None
        if o.warm_start > 0 and n >= 2 and instance.capacity is None:  # OR-Tools' warm start counts no seats
            warm, stats["warm_start"] = routing_warm_start(layer.dist, n, min(o.warm_start, budget or o.warm_start))
        if start is not None and (warm is None or sequence_cost(layer.dist, start) < sequence_cost(layer.dist, warm)):
            warm, stats["warm_from"] = start, "bounded-dp"
        t_bc = time.perf_counter()
        left = None if budget is None else max(0.1, budget - (t_bc - since))
        from lavp_bench.algorithms.branch_cut import solve_branch_and_cut  # SCIP: the [mip] extra

        try:
            res = solve_branch_and_cut(layer.dist, n, time_limit=left, warm_start=warm, cuts=o.cuts, seed=seed,
                                       heuristic_effort=1.0 if limit is None else min(1.0, limit / 10.0),
                                       capacity=instance.capacity)
        except ValueError as e:  # no sequence of finite cost
            return SolverOutput(None, "incomplete", str(e), prep_s=t1 - t0, solve_s=time.perf_counter() - t1)
        t2 = time.perf_counter()
        offset = t_bc - t1  # trace times count from the start of sequencing, warm start included
        floor = max(floor, in_arc_bound(layer.dist, n))  # holds before SCIP's first LP too
        proven, bound = res.proven, min(max(res.bound, floor), res.cost)
        proven = proven or bound >= res.cost - 1e-9 * max(1.0, abs(res.cost))  # the tour meets the bound given
        gap = 0.0 if proven else (res.cost - bound) / max(abs(res.cost), 1e-12)
        stats.update(res.stats)
        stats.update(method=res.method, nodes=res.stats.get("nodes", 0), gap=gap, sequence=res.order,
                     trace=[[t + offset, _finite(inc), max(floor, b)] for t, inc, b in res.trace],
                     time_limit_s=left, path_method=layer.method, path_searches=layer.n_searches)
        walk, distance, trimmed = walk_for_sequence(instance, layer, res.order, res.cost)
        stats["walk_s"] = time.perf_counter() - t2
        notes = [] if proven else [f"time limit: best tour {res.cost:.6g}, certified bound {bound:.6g} "
                                   f"(gap at most {100 * gap:.3g} %)"]
        if trimmed:  # as on the DP path: a walk below the sequence cost voids the bound too
            stats["trimmed"] = True
            proven, bound = False, None
            notes.append(f"walk ends the route early ({distance:.6f} < sequence cost {res.cost:.6f})")
        return SolverOutput(walk, message="; ".join(notes), prep_s=t1 - t0, solve_s=t2 - t1,
                            claimed_distance=distance, bound=bound, proven_optimal=proven, stats=stats,
                            stops=stops_for_sequence(instance, layer, res.order))


def dp_time_estimate(dist: np.ndarray, n: int, drop: int = 3) -> float:
    """Seconds the DP would take on ``dist`` (``n`` users) on this machine now: the DP timed on the
    sub-instance of the first ``n - drop`` users, scaled by its ``N^2 3^N`` work (at least 0.2 s).
    The DP's work does not depend on the costs, only on N, so the sub-instance's time scales."""
    k = max(1, n - drop)
    idx = [0, *range(1, k + 1), *range(n + 1, n + k + 1), 2 * n + 1]
    t = time.perf_counter()
    try:
        solve_sequence_dp(np.asarray(dist, dtype=np.float64)[np.ix_(idx, idx)], k, max(k, DEFAULT_MAX_USERS))
    except ValueError:  # the sub-instance has no finite sequence: its time still measures the work
        pass
    return max(0.2, (time.perf_counter() - t) * 3.0 ** (n - k) * (n / k) ** 2)


def bounded_budget(n: int) -> int:
    """``method=auto``'s label budget for the bounded DP on ``n`` users: within the plain DP's range
    :data:`BOUNDED_SHARE` of the DP's time (``N^2 3^N`` steps, at least 200,000 labels: ~30 ms),
    so a failed attempt costs the same on any machine; above it :data:`BOUNDED_MAX_GENERATED`
    (its memory), with a time limit (:func:`bounded_seconds`)."""
    if n <= DEFAULT_MAX_USERS:
        return max(200_000, int(BOUNDED_SHARE * _BOUNDED_RATE_RATIO * n * n * 3 ** n))
    return BOUNDED_MAX_GENERATED


def bounded_seconds(n: int, seconds: float | None, share: float = BOUNDED_TIME_SHARE) -> float | None:
    """``method=auto``'s time limit for the bounded DP on ``n`` users: above the plain DP's range
    ``share`` of ``seconds`` (the time left; None: none), so branch-and-cut keeps the rest where
    the bounded DP gives up. A clock, not a label count: the label rate differs 5x between 3
    tables without seats (~13-15 M a second) and 10 under seats (~3 M), so a count at one rate gave
    the unlimited runs a fifth of their share. None within the DP's range (:func:`bounded_budget`)."""
    if n <= DEFAULT_MAX_USERS or seconds is None:
        return None
    return max(0.0, share * seconds)


def _finite(v: float | None) -> float | None:
    """A trace incumbent for JSON: None where there is none yet (inf)."""
    return None if v is None or not math.isfinite(v) else float(v)


def in_arc_bound(dist: np.ndarray, n: int) -> float:
    """A lower bound valid before any search: every spot but IS is entered exactly once, from a spot
    other than itself and CP, so the optimum is at least the sum of those cheapest in-arcs."""
    d = np.array(dist, dtype=np.float64)
    np.fill_diagonal(d, np.inf)
    d[2 * n + 1, :] = np.inf
    return float(d[:, 1:].min(axis=0).sum())


def routing_warm_start(dist: np.ndarray, n: int, seconds: float) -> tuple[list[int] | None, dict[str, Any]]:
    """OR-Tools routing's sequence on ``dist`` after ``seconds`` (None if it found none), through the
    solver registry (``solvers.ortools_pd`` imports this module), and its cost and status."""
    big = float(np.where(np.isfinite(dist), dist, 0).max(initial=0)) * len(dist) + 1
    inst = parse_instance({"format": "lavp-instance/1", "name": "warm-start",
                           "costs": np.where(np.isfinite(dist), dist, big).tolist(), "start": 0,
                           "car_park": 2 * n + 1, "users": [{"pickup": u, "dropoff": n + u} for u in range(1, n + 1)]})
    out = parse_spec(f"ortools:time_limit={seconds:g}").build().solve(inst, seed=0)
    seq = out.stats.get("sequence") if out.status == "ok" else None
    return seq, {"seconds": seconds, "status": out.status, "cost": None if seq is None else sequence_cost(dist, seq)}
