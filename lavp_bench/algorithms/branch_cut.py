"""Branch-and-cut for the pickup-and-delivery TSP (TSPPD) over a spot distance matrix.

The exact sequencing engine beyond the DP (:func:`lavp_bench.algorithms.sequencing.solve_sequence_dp`,
practical to N~14): it proves optima of far larger instances and, on a time limit, returns its
best tour with a certified lower bound.

Formulation. A binary ``x_a`` per usable arc ``a = (u, v)`` of the ``2N+2`` spots (``0`` start,
``1..N`` pick-ups, ``N+1..2N`` drop-offs, ``2N+1`` end); costs may be asymmetric, zero or
``inf`` and need no triangle inequality. Arcs no valid path uses are never created: into the
start, out of the end, start -> D_i, P_i -> end, D_i -> P_i, start -> end (N >= 1) and ``inf``
arcs. Out-degree 1 for every spot but the end, in-degree 1 for every spot but the start. The
rest is enforced and strengthened by one SCIP constraint handler (:mod:`._separation` holds the
numba kernels):

- integral LP solutions (and candidate solutions of SCIP's heuristics) are followed from the
  start; each cycle gets a subtour cut, each pair served in the wrong order the precedence cut
  of the path's prefix up to ``D_i``: this alone makes the model correct (``cuts=False``);
- with ``cuts=True`` fractional LP solutions are separated by max-flows on the support graph:
  subtour cuts in pi- and sigma-strengthened form, precedence cuts ``x(delta+(S)) >= 2`` for
  ``S`` holding the start and ``D_i`` but not ``P_i`` or the end, and the three sub-path cuts
  of each pair (start -> P_i avoiding D_i, D_i -> end avoiding P_i, P_i -> D_i avoiding both
  ends), see :func:`._separation.separate`; precedence cuts lose the arcs that can be neither
  the first nor the last crossing when that makes them more violated, other plain cuts
  ``x(delta+(S)) >= r`` go in as whichever equivalent row (cut, ``x(A(S))`` or ``x(A(V-S))``
  bound) has fewest arcs (:func:`._separation.cut_rows`); 2-pair precedence-cycle cuts
  ``x(A({P_a, D_b})) + x(A({P_b, D_a})) <= 1`` are enumerated;
- generalised order constraints (Ruland & Rodin; Dumitrescu et al. 2010) with two and three sets,
  grown greedily from every pair / triple seed (:func:`._separation.separate_goc`): the family
  that closes most of the root gap (``benchmarks/exact_root_ablation.py``; ``families=`` switches
  each family off for such ablations);
- the same constraints separated by minimum cuts (``goc-cut``, :func:`._separation.separate_goc_cuts`),
  exact for every seed pattern of two sets, then of three; at the root the greedy growth runs only
  where these do not (N > 60: the root was worse on all four ablation instances with both on
  than with the cuts alone; in the tree it stays, cheaper than a max-flow per pair at every
  round). The greedy growth misses violated ones
  (on prob25a's root point a separation MIP and this family found a violation of 0.25 where the
  growth found at most 0.04). They cost ~N^2 / 2 (two sets) and ~N^3 / 3 (three) max-flows, so a
  round tries them only when the cheaper families found no violated row, three sets only at the
  root, and neither on large instances (:data:`_GOC_CUT_MAX_USERS`);
- opt-in (``families=`` with ``section-flow``): three-section flow cuts, an LP per pair at the root
  when nothing else is violated (:func:`._separation.section_flow_rows`). They cut off the point
  where the families above stop, but moved prob25a's root by 0.05 points for ~3 s a round: the
  root gap left there (9.6 %) is not one that GOC or pair-wise flow structure closes.

SCIP runs single-threaded, quiet, without presolve, restarts or symmetry handling (it cannot see
the precedences, so its symmetries are not the problem's), with its own primal heuristics off
(their tours nearly always fail the precedence check) and its generic separators at their fast
setting (both measured faster on Euclidean N=15-20), less Gomory cuts and rapid learning (2/3 of
the time on Dumitrescu N=15 for a handful of applied cuts). Each round adds at most ``4N+20`` of
its violated rows, the most violated first.

From N = 41 on (:data:`_LP_ROOT_USERS`) the root LP is first solved by a cut-and-price loop in HiGHS
over a core of the arcs (:mod:`._root_lp`: SCIP's own root did not converge within 60 s at N=100,
its LP over ~40k arcs and its row adding the cost; HiGHS converged in ~10 s), the same separation
tiers, its bound a Lagrangian one valid over all arcs; its binding cuts then start SCIP's model and
the reported bound is the larger of the two.

Incumbents: a cheapest-insertion tour improved by iterated local search (:mod:`.incumbent`),
the caller's warm start, and an LP-guided rounding run at the root and then every few nodes.

Soundness of the bound. Every cut is valid for every feasible path, so SCIP's global dual bound
is a lower bound up to floating-point tolerances of the LP (SCIP's dual feasibility tolerance,
1e-7 per reduced cost, over tours of at most ``2N+1`` arcs, and its pruning epsilon 1e-9). The
reported ``bound`` is SCIP's dual bound less :data:`BOUND_TOL` relative (``max(1, |bound|)``) and
``1e-6 * (2N+1)`` absolute, ten times the reduced-cost tolerance summed over a tour's arcs; on
matrices whose finite entries are all integers
(then every tour costs an integer) it is rounded up to the next integer after that subtraction.
It is never above the cost of the returned tour. ``proven`` means ``cost - bound <=
2 * BOUND_TOL * max(1, |cost|)`` plus that absolute slack (with integer costs: ``bound == cost``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Collection, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
from pyscipopt import SCIP_LPSOLSTAT, SCIP_PARAMSETTING, SCIP_RESULT, Conshdlr, Model, quicksum

from . import _root_lp
from . import _separation as sep
from ._capacity import Seats, usable_arcs
from .bounded_dp import ReducedCosts
from .incumbent import improve, lp_guided_tour, penalised
from .pdtsp_search import search
from .sequencing import is_valid_sequence, sequence_cost

__all__ = ["SequencingResult", "solve_branch_and_cut", "lower_bound", "root_reduced_costs", "heuristic_tour", "BOUND_TOL", "FAMILIES",
           "DEFAULT_FAMILIES"]

#: Relative safety margin subtracted from SCIP's dual bound (see the module docstring).
BOUND_TOL = 1e-6
_NODE_HEUR_FREQ = 10  # the LP-guided rounding runs at every this many nodes after the root
#: The deepest tree level at which the GOC by minimum cuts with m sets are separated (three sets:
#: the root only; at every node they made prob25e's tree slower), and the largest N: one call
#: took 0.4 / 0.8 / 6.9 s with two sets at N = 35 / 60 / 100 and 1.7 / 18 s with three at N = 35 / 60
#: (a numba call cannot be stopped by the time limit).
_GOC_CUT_DEPTH = {2: 1_000_000, 3: 0}
_GOC_CUT_MAX_USERS = {2: 60, 3: 40}
#: The three-section flow LPs (N per round, ~0.1 s each at N=25) run at the root only, to this N.
_SECTION_MAX_USERS = 40
#: From this N on the root LP is solved first by the cut-and-price loop in HiGHS (:mod:`._root_lp`),
#: SCIP taking over its binding cuts for the tree, and each spot's this many cheapest out- and
#: in-arcs start its core (module docstring of :mod:`._root_lp` for why).
_LP_ROOT_USERS = 41
_LP_ROOT_CORE = 10

#: The separated cut families (``families=`` of :func:`solve_branch_and_cut`), in the order of the
#: switch mask: the kernel families of :func:`._separation.separate`, then the row generators.
FAMILIES = ("subtour", "precedence", "pi", "sigma", "pair-path", "pair-cycle", "goc", "goc-cut",
            "section-flow")
#: The families separated by default: all but ``section-flow`` (an LP per pair at the root, ~3 s a
#: round at N=25 for 0.05 points of root gap on prob25a: measured, opt-in).
DEFAULT_FAMILIES = FAMILIES[:-1]

Progress = Callable[[float, "float | None", float], None]


@dataclass(frozen=True)
class SequencingResult:
    """The outcome of :func:`solve_branch_and_cut`.

    ``order`` is a valid sequence (start first, end last, every pick-up before its drop-off),
    ``cost`` its exact float64 cost on ``dist`` (``inf`` only when no finite tour was found);
    ``bound`` a certified lower bound on the optimum; ``proven`` whether ``bound`` meets
    ``cost`` (see the module docstring for the tolerance). ``method``: ``"branch-and-cut"``,
    ``"lp-bound"`` (root only) or ``"trivial"`` (N <= 1). ``stats``: nodes, cuts by family, LP
    rounds, root bound, times to the first and best incumbent, ... ``trace``: ``(seconds,
    incumbent or None, bound)`` points over time, the anytime curve.
    """

    order: list[int]
    cost: float
    bound: float
    proven: bool
    method: str
    stats: dict = field(default_factory=dict)
    trace: list[tuple[float, float | None, float]] = field(default_factory=list)

    @property
    def gap(self) -> float:
        """Relative gap ``(cost - bound) / cost`` (0 when proven, ``inf`` without a tour)."""
        if self.proven:
            return 0.0
        if not math.isfinite(self.cost):
            return math.inf
        return max(0.0, self.cost - self.bound) / max(abs(self.cost), 1e-12)


# ------------------------------------------------------------------------------ the instance


def _check(dist: np.ndarray, n_users: int) -> tuple[np.ndarray, int]:
    if isinstance(n_users, bool) or not isinstance(n_users, (int, np.integer)) or n_users < 0:
        raise ValueError(f"n_users must be a non-negative integer, got {n_users!r}")
    n = int(n_users)
    d = np.asarray(dist, dtype=np.float64)
    if d.shape != (2 * n + 2, 2 * n + 2):
        raise ValueError(f"dist must be ({2 * n + 2}, {2 * n + 2}) for {n} users, got {d.shape}")
    if np.isnan(d).any():
        raise ValueError("dist contains NaN")
    if (d == -np.inf).any():
        raise ValueError("dist contains -inf")
    return d, n


def _usable_arcs(d: np.ndarray, n: int) -> np.ndarray:
    """``(V, V)`` mask of the arcs some valid finite-cost path may use."""
    nv = 2 * n + 2
    end = nv - 1
    ok = np.isfinite(d)
    np.fill_diagonal(ok, False)
    ok[:, 0] = False
    ok[end, :] = False
    p = np.arange(1, n + 1)
    ok[0, n + p] = False
    ok[p, end] = False
    ok[n + p, p] = False
    if n >= 1:
        ok[0, end] = False
    return ok


def _integral_costs(d: np.ndarray, usable: np.ndarray) -> bool:
    c = d[usable]
    return bool(np.all(c == np.round(c)) and np.all(np.abs(c) < 2.0 ** 50))


def _certify(raw: float, integral: bool, slack: float = 0.0) -> float:
    """SCIP's dual bound made safe against LP tolerances (module docstring): less :data:`BOUND_TOL`
    relative and ``slack`` absolute (the tolerances summed over a tour's arcs)."""
    if not math.isfinite(raw):
        return raw
    b = raw - BOUND_TOL * max(1.0, abs(raw)) - slack
    return float(math.ceil(b)) if integral else b


def _family_mask(families: Collection[str] | None) -> np.ndarray:
    """The switch mask of the separation: kernel kinds 0..5 (subtour counts twice: pi and sigma
    forms), then the row generators from index 6 on."""
    names = set(DEFAULT_FAMILIES if families is None else families)
    unknown = names - set(FAMILIES)
    if unknown:
        raise ValueError(f"unknown cut families {sorted(unknown)}; known: {', '.join(FAMILIES)}")
    on = [f in names for f in FAMILIES]
    return np.array([on[0], *on], np.bool_)


# --------------------------------------------------------------------------------- heuristics


def heuristic_tour(dp: np.ndarray, n: int, *, seed: int, effort: float, capacity: int | None = None) -> np.ndarray:
    """The tour branch-and-cut starts from: the suite's PDTSP heuristic
    (:func:`~lavp_bench.algorithms.pdtsp_search.search`) for a number of ruin-and-recreate steps, so
    the start is reproducible by seed (about 0.1-0.8 s at ``effort=1`` for N = 12-100; at N=35 it is
    3-5 % below the former insertion + iterated local search start). ``dp`` has no ``inf``
    (:func:`penalised`)."""
    return search(dp, n, time_limit=math.inf, seed=seed, iterations=max(100, int(2000 * effort)),
                  capacity=capacity).seq


def _initial_tour(dp: np.ndarray, n: int, warm_start: Sequence[int] | None, seed: int,
                  effort: float, seats: Seats) -> np.ndarray:
    seq = heuristic_tour(dp, n, seed=seed, effort=effort, capacity=seats.capacity)
    if warm_start is not None:
        if not is_valid_sequence(warm_start, n) or not seats.fits(warm_start):
            raise ValueError(f"warm_start is not a valid sequence for {n} users (within the capacity)")
        w = np.asarray(warm_start, dtype=np.int64)
        w = improve(dp, n, w) if seats.capacity is None else w  # improve's moves do not count seats
        if sequence_cost(dp, w) < sequence_cost(dp, seq):
            seq = w
    return seq


# ------------------------------------------------------------------------------------ solver


class _Handler(Conshdlr):
    """Enforces and separates the path, subtour and precedence structure (module docstring)."""

    def __init__(self, solver: _BranchAndCut) -> None:
        self.s = solver

    def conslock(self, constraint, locktype, nlockspos, nlocksneg):
        for v in self.s.vars_for_locks():
            self.model.addVarLocksType(v, locktype, nlockspos + nlocksneg, nlockspos + nlocksneg)

    def conscheck(self, constraints, solution, checkintegrality, checklprows, printreason, completely):
        ok = self.s.check(self.s.values(solution))
        return {"result": SCIP_RESULT.FEASIBLE if ok else SCIP_RESULT.INFEASIBLE}

    def consenfolp(self, constraints, nusefulconss, solinfeasible):
        x = self.s.values(None)
        self.s.observe()
        if self.s.enforce(x):
            return {"result": SCIP_RESULT.SEPARATED}
        return {"result": SCIP_RESULT.FEASIBLE}

    def consenfops(self, constraints, nusefulconss, solinfeasible, objinfeasible):
        ok = self.s.check(self.s.values(None))
        return {"result": SCIP_RESULT.FEASIBLE if ok else SCIP_RESULT.INFEASIBLE}

    def conssepalp(self, constraints, nusefulconss):
        x = self.s.values(None)
        self.s.observe()
        self.s.lp_heuristic(x)
        return {"result": SCIP_RESULT.SEPARATED if self.s.separate(x) else SCIP_RESULT.DIDNOTFIND}


class _BranchAndCut:
    """One solve: the SCIP model, the arc list and the bookkeeping of cuts, trace and stats."""

    def __init__(self, d: np.ndarray, n: int, *, cuts: bool, seed: int, t0: float,
                 progress: Progress | None, families: Collection[str] | None = None,
                 capacity: int | None = None, lp_root: bool | None = None,
                 core_arcs: int = _LP_ROOT_CORE) -> None:
        """``lp_root``: solve the root by the HiGHS loop first (None: from :data:`_LP_ROOT_USERS`
        users on; only with ``cuts`` and where ``highspy`` is installed); ``core_arcs``: its starting
        core per spot and direction."""
        self.d, self.n, self.cuts, self.t0, self.progress = d, n, cuts, t0, progress
        self.seed = seed
        self.lp_root = cuts and (n >= _LP_ROOT_USERS if lp_root is None else lp_root) and _root_lp.available()
        self.core_arcs = core_arcs
        self.fam = _family_mask(families)
        self.max_cuts = 4 * n + 20  # per separation round
        self.nv = 2 * n + 2
        usable = _usable_arcs(d, n) & usable_arcs(n, capacity)  # seats: no arc an overload needs
        self.integral = _integral_costs(d, usable)
        # SCIP's dual feasibility tolerance is absolute (1e-7 per reduced cost, in objective units):
        # 10x that over the 2N+1 arcs of a tour covers optima that are small against N
        self.slack = 1e-6 * (2 * n + 1)
        self.tail, self.head = (a.astype(np.int64) for a in np.nonzero(usable))
        self.cost = d[self.tail, self.head]
        self.arc_id = np.full((self.nv, self.nv), -1, np.int64)
        self.arc_id[self.tail, self.head] = np.arange(len(self.tail))
        self.seats = Seats(n, capacity, self.tail, self.head, self.arc_id)
        self.dp = penalised(d)
        self.counts = dict.fromkeys(sep.KIND_NAMES, 0)
        self.lp_rounds = 0
        self.root_lp: float | None = None  # best LP value seen at the root (after its cuts)
        self.left_root = False
        self.trace: list[tuple[float, float | None, float]] = []
        self.t_first: float | None = None
        self.t_best: float | None = None
        self.best_cost = math.inf
        self.nodes_seen = -1

        m = Model()
        m.hideOutput()
        m.setParam("randomization/randomseedshift", int(seed) % 1_000_003)  # its range is narrower than int
        m.setParam("misc/usesymmetry", 0)  # SCIP cannot see the precedences: its symmetries are not ours
        m.setParam("presolving/maxrestarts", 0)
        m.setPresolve(SCIP_PARAMSETTING.OFF)
        m.setParam("parallel/maxnthreads", 1)
        m.setHeuristics(SCIP_PARAMSETTING.OFF)
        m.setSeparating(SCIP_PARAMSETTING.FAST)
        # Gomory cuts took 2/3 of the time at N=15 for 13 applied cuts; rapid learning runs a sub-MIP
        m.setParam("separating/gomory/freq", -1)
        m.setParam("separating/rapidlearning/freq", -1)
        # strong branching on fewer candidates: at the defaults it took half the time of N=15 trees
        # of a few nodes; without it (pseudo-costs only) the bound moved less per second
        m.setParam("branching/relpscost/initcand", 8)
        m.setParam("branching/relpscost/maxlookahead", 3)
        self.model = m
        self.x = [m.addVar(vtype="B", obj=float(c), name=f"x{a}") for a, c in enumerate(self.cost)]
        for u in range(self.nv - 1):
            arcs = np.flatnonzero(self.tail == u)
            m.addCons(quicksum(self.x[a] for a in arcs) == 1, name=f"out{u}")
        for v in range(1, self.nv):
            arcs = np.flatnonzero(self.head == v)
            m.addCons(quicksum(self.x[a] for a in arcs) == 1, name=f"in{v}")
        if self.integral:
            m.setObjIntegral()
        self.handler = _Handler(self)
        m.includeConshdlr(self.handler, "tsppd", "TSPPD path, subtours and precedences",
                          sepapriority=100000, enfopriority=-100, chckpriority=-100,
                          sepafreq=1 if cuts else -1, propfreq=-1, eagerfreq=-1,
                          maxprerounds=0, needscons=False)
        self.tx: list | None = None

    # -- SCIP plumbing

    def vars_for_locks(self) -> list:
        # stage 1 = PROBLEM: the original variables; later (transforming .. freeing) the transformed ones
        return self.x if self.model.getStage() <= 1 else self._tvars()

    def _tvars(self) -> list:
        if self.tx is None:
            self.tx = [self.model.getTransformedVar(v) for v in self.x]
        return self.tx

    def values(self, sol) -> np.ndarray:
        """The arc values of ``sol`` (``None``: the current LP or pseudo solution)."""
        get = self.model.getSolVal
        return np.fromiter((get(sol, v) for v in self._tvars()), np.float64, len(self.x))

    def _add_row(self, arcs: np.ndarray, lhs: float | None, rhs: float | None, force: bool,
                 coefs: np.ndarray | None = None) -> None:
        m = self.model
        row = m.createEmptyRowUnspec(name="tsppd", lhs=lhs, rhs=rhs, local=False, removable=True)
        m.cacheRowExtensions(row)
        tx = self._tvars()
        if coefs is None:
            for a in arcs:
                m.addVarToRow(row, tx[a], 1.0)
        else:
            for a, c in zip(arcs, coefs):
                m.addVarToRow(row, tx[a], float(c))
        m.flushRowExtensions(row)
        m.addCut(row, forcecut=force)
        m.addPoolCut(row)
        m.releaseRow(row)

    def _violated(self, x: np.ndarray, rows: list, force: bool) -> list:
        """The rows violated by ``x`` (every row when ``force``, else the :attr:`max_cuts` most
        violated: row building in Python and LP size, not separation, dominate a round)."""
        scored = []
        for arcs, lo, hi, kind in rows:
            act = float(x[arcs].sum())
            viol = (lo - act) if lo is not None else (act - hi)
            if viol > sep.VIOLATION_EPS or force:
                scored.append((viol, (arcs, lo, hi, kind)))
        if not force:
            scored.sort(key=lambda r: -r[0])
            del scored[self.max_cuts:]
        return [row for _, row in scored]

    def _add_cuts(self, x: np.ndarray, rows: list, force: bool) -> int:
        """Adds the rows of :meth:`_violated` to SCIP; returns how many."""
        chosen = self._violated(x, rows, force)
        for arcs, lo, hi, kind in chosen:
            self._add_row(arcs, lo, hi, force)
            self.counts[sep.KIND_NAMES[kind]] += 1
        return len(chosen)

    # -- callbacks

    def _succ(self, x: np.ndarray) -> np.ndarray:
        succ = np.full(self.nv, -1, np.int64)
        on = x > 0.5
        succ[self.tail[on]] = self.head[on]
        return succ

    def check(self, x: np.ndarray) -> bool:
        order, *_ = sep.check_integral(self.n, self._succ(x))
        return len(order) > 0 and self.seats.fits(order)

    def enforce(self, x: np.ndarray) -> bool:
        """Cuts off an integral LP solution that is not a valid path; False if it is one."""
        order, T, H, kind, rhs = sep.check_integral(self.n, self._succ(x))
        if len(order):
            return self.seats.enforce(x, order, self._add_row)
        rows = sep.cut_rows(self.n, self.tail, self.head, x, T, H, kind, rhs)
        return self._add_cuts(x, rows, force=True) > 0

    def _tiers(self, x: np.ndarray, depth: int) -> Iterator[list]:
        """The candidate rows of one separation round in tiers, each computed only when asked for
        (the caller stops at the first tier with a violated row): the max-flow kernels, precedence
        cycles and greedy GOC (not at the root where the minimum-cut GOC run); the GOC by minimum
        cuts with two sets (~N^2 / 2 max-flows); with three (~N^3 / 3)."""
        on = x > sep.SUPPORT_EPS
        t, h, xs = self.tail[on], self.head[on], x[on]
        T, H, kind, rhs = sep.separate(self.n, t, h, xs, self.fam[:6])
        rows = sep.cut_rows(self.n, self.tail, self.head, x, T, H, kind, rhs)
        if self.fam[6]:
            rows += sep.pair_cycle_rows(self.n, t, h, xs, self.arc_id)
        if self.fam[7] and not (self.fam[8] and self.n <= _GOC_CUT_MAX_USERS[2] and depth == 0):
            rows += sep.goc_rows(self.n, t, h, xs, self.tail, self.head)
        yield rows
        for m in (2, 3):
            if not self.fam[8] or depth > _GOC_CUT_DEPTH[m] or self.n > _GOC_CUT_MAX_USERS[m]:
                break
            yield sep.goc_rows(self.n, t, h, xs, self.tail, self.head, by_cuts=(m, m))

    def separate(self, x: np.ndarray) -> bool:
        """One separation round: the tiers of :meth:`_tiers` (with the seat cuts beside the
        first), then the opt-in section flows."""
        self.lp_rounds += 1
        depth = self.model.getDepth()
        for k, rows in enumerate(self._tiers(x, depth)):
            if self._add_cuts(x, rows, force=False) + (self.seats.separate(x, self._add_row) if k == 0 else 0):
                return True
        if self.fam[9] and depth == 0 and self.n <= _SECTION_MAX_USERS:
            on = x > sep.SUPPORT_EPS
            t, h, xs = self.tail[on], self.head[on], x[on]
            rows = sep.section_flow_rows(self.n, t, h, xs, self.tail, self.head)
            for arcs, coefs, beta in rows[:self.max_cuts]:
                self._add_row(arcs, None, beta, False, coefs)
                self.counts["section-flow"] += 1
            return bool(rows)
        return False

    def lp_heuristic(self, x: np.ndarray) -> None:
        m = self.model
        nodes = m.getNNodes()
        if m.getDepth() > 0 and (nodes == self.nodes_seen or nodes % _NODE_HEUR_FREQ):
            return
        self.nodes_seen = nodes
        xmat = np.zeros((self.nv, self.nv))
        xmat[self.tail, self.head] = x
        self.try_tour(lp_guided_tour(self.dp, self.n, xmat))

    def try_tour(self, seq: np.ndarray) -> None:
        arcs = self.arc_id[seq[:-1], seq[1:]]
        if (arcs < 0).any():
            return
        cost = float(self.cost[arcs].sum())
        if cost >= self.best_cost - 1e-9 * max(1.0, abs(cost)):
            return
        m = self.model
        sol = m.createSol(None)
        tx = self._tvars()
        for a in arcs:
            m.setSolVal(sol, tx[a], 1.0)
        if m.trySol(sol, printreason=False):
            self.note_incumbent(cost)

    def note_incumbent(self, cost: float) -> None:
        now = time.perf_counter() - self.t0
        if self.t_first is None:
            self.t_first = now
        if cost < self.best_cost:
            self.best_cost, self.t_best = cost, now

    def observe(self) -> None:
        """Records the root bound and a trace point when the incumbent or the bound moved."""
        m = self.model
        if m.getDepth() == 0 and m.getLPSolstat() == SCIP_LPSOLSTAT.OPTIMAL:
            lp = m.getLPObjVal()
            self.root_lp = lp if self.root_lp is None else max(self.root_lp, lp)
        elif m.getDepth() > 0 and not self.left_root:
            # the root's children inherit its final bound: the global dual bound is the root's now
            self.left_root = True
            self.root_lp = max(self.root_lp or -math.inf, m.getDualbound())
        primal = m.getPrimalbound()
        if primal < self.best_cost:
            self.note_incumbent(primal)
        self.point(m.getDualbound())

    def point(self, raw_bound: float) -> None:
        inc = self.best_cost if math.isfinite(self.best_cost) else None
        b = _certify(raw_bound, self.integral, self.slack)
        if inc is not None:
            b = min(b, inc)
        if not self.trace or self.trace[-1][1] != inc or self.trace[-1][2] < b:
            t = time.perf_counter() - self.t0
            self.trace.append((t, inc, b))
            if self.progress is not None:
                self.progress(t, inc, b)

    # -- the root by HiGHS (:mod:`._root_lp`)

    def root_by_lp(self, seq: np.ndarray, time_limit: float) -> tuple[_root_lp.RootLP, np.ndarray]:
        """The root LP by the cut-and-price loop within ``time_limit`` seconds, separated by the
        tiers of :meth:`_tiers` (the first with a violated row, its :attr:`max_cuts` most violated),
        each LP point rounded by the LP-guided heuristic. Returns the loop's result and the best tour
        (``seq`` or a rounded one)."""
        best = [seq]
        arcs0 = self.arc_id[seq[:-1], seq[1:]]
        if (arcs0 >= 0).all():
            self.note_incumbent(float(self.cost[arcs0].sum()))

        def separate(x: np.ndarray) -> list:
            self.lp_rounds += 1
            for rows in self._tiers(x, 0):
                chosen = self._violated(x, rows, force=False)
                if chosen:
                    for *_, kind in chosen:
                        self.counts[sep.KIND_NAMES[kind]] += 1
                    return chosen
            return []

        def on_point(x: np.ndarray, raw: float) -> None:
            self.root_lp = raw if self.root_lp is None else max(self.root_lp, raw)
            xmat = np.zeros((self.nv, self.nv))
            xmat[self.tail, self.head] = x
            tour = lp_guided_tour(self.dp, self.n, xmat)
            arcs = self.arc_id[tour[:-1], tour[1:]]
            if (arcs >= 0).all() and self.seats.fits(tour):
                cost = float(self.cost[arcs].sum())
                if cost < self.best_cost - 1e-9 * max(1.0, abs(cost)):
                    best[0] = tour
                    self.note_incumbent(cost)
            self.point(raw)

        core = _root_lp.initial_core(self.cost, self.tail, self.head, self.nv, self.core_arcs, seq, self.arc_id)
        root = _root_lp.cut_and_price(self.cost, self.tail, self.head, self.nv, core, separate, time_limit,
                                      on_point=on_point, seed=self.seed)
        return root, best[0]

    def add_root_rows(self, root: _root_lp.RootLP) -> None:
        """The binding cuts of the HiGHS root as SCIP constraints (removable rows of the initial LP)."""
        m = self.model
        for (arcs, lo, hi, _), keep in zip(root.rows, root.binding):
            if keep:
                expr = quicksum(self.x[a] for a in arcs)
                m.addCons(expr >= lo if lo is not None else expr <= hi, name="root", removable=True)

    # -- the solve

    def solve(self, seq: np.ndarray, time_left: float, node_limit: int | None) -> SequencingResult:
        m = self.model
        lp_root = None
        if self.lp_root:
            t = time.perf_counter()
            lp_root, seq = self.root_by_lp(seq, time_left)
            self.add_root_rows(lp_root)
            time_left -= time.perf_counter() - t
        # SCIP goes on from the HiGHS root's cuts with the time left (its own generic cuts added
        # 0.4-0.9 % of root bound at N=25-37 on RBO00 Class1), and is not started without any
        run_scip = lp_root is None or time_left > 0.05
        m.setParam("limits/time", max(time_left, 0.01))
        if node_limit is not None:
            m.setParam("limits/nodes", node_limit)
        arcs = self.arc_id[seq[:-1], seq[1:]]
        if (arcs >= 0).all():
            sol = m.createSol(None)
            for a in arcs:
                m.setSolVal(sol, self.x[a], 1.0)
            if m.addSol(sol):
                self.note_incumbent(float(self.cost[arcs].sum()))
        self.point(-math.inf)
        if run_scip:
            m.optimize()
            status = m.getStatus()
        else:
            status = "root-lp" if lp_root is not None and lp_root.converged else "timelimit"
        if status == "infeasible":
            raise ValueError("no sequence has finite cost (some spots are unreachable from others)")
        if run_scip and m.getNSols() > 0:
            best = m.getBestSol()
            order, *_ = sep.check_integral(self.n, self._succ(self.values(best)))
            if len(order) and sequence_cost(self.d, order) <= sequence_cost(self.d, seq):
                seq = order
        order = [int(v) for v in seq]
        cost = sequence_cost(self.d, order)
        bound = _certify(m.getDualbound(), self.integral, self.slack) if run_scip else -math.inf
        if status == "optimal":
            bound = max(bound, _certify(m.getPrimalbound(), self.integral, self.slack))
        if lp_root is not None:  # both are lower bounds on the optimum
            bound = max(bound, _certify(lp_root.raw, self.integral, self.slack))
        bound = min(bound, cost)
        proven = math.isfinite(cost) and cost - bound <= 2 * BOUND_TOL * max(1.0, abs(cost)) + self.slack
        self.note_incumbent(cost)
        self.point(bound)
        stats = {
            "status": status,
            "nodes": m.getNNodes() if run_scip else 0,
            "lp_rounds": self.lp_rounds,
            "cuts": {**self.counts, **self.seats.counts},
            "root_bound": (bound if not self.left_root or self.root_lp is None
                           else min(_certify(self.root_lp, self.integral, self.slack), bound)),
            "time_first_incumbent": self.t_first,
            "time_best_incumbent": self.t_best,
            "arcs": len(self.tail),
            "integral_costs": self.integral,
        }
        if lp_root is not None:
            stats["lp_root"] = {"converged": lp_root.converged, "rounds": lp_root.rounds, "core": lp_root.core,
                                "rows": len(lp_root.rows), "binding": int(lp_root.binding.sum()),
                                "bound": _certify(lp_root.raw, self.integral, self.slack), **lp_root.profile}
        method = "lp-bound" if node_limit == 1 else "branch-and-cut"
        return SequencingResult(order, cost, bound, bool(proven), method, stats, list(self.trace))


def solve_branch_and_cut(dist: np.ndarray, n_users: int, *, time_limit: float | None = None,
                         warm_start: Sequence[int] | None = None, cuts: bool = True, seed: int = 0,
                         node_limit: int | None = None, heuristic_effort: float = 1.0,
                         progress: Progress | None = None,
                         families: Collection[str] | None = None,
                         capacity: int | None = None) -> SequencingResult:
    """Optimal (or best found, with a certified bound) pick-up/drop-off order for ``dist``.

    ``dist`` is ``(2N+2, 2N+2)`` in the spot convention (asymmetric, zero and ``inf`` entries
    allowed). ``time_limit`` (seconds, the whole call) stops the search with the best tour and
    the certified bound; ``warm_start`` a valid sequence to start from; ``cuts=False`` keeps only
    the cuts needed for correctness (integral solutions), the "plain MIP"; ``node_limit=1``
    gives the root bound only; ``heuristic_effort`` scales the iterated local search run before
    the search (0: cheapest insertion only); ``progress(seconds, incumbent, bound)`` is called on
    every trace point; ``families`` the separated cut families (:data:`FAMILIES`, default
    :data:`DEFAULT_FAMILIES`; the ablation switch, ``cuts=False`` turns all of them off); ``capacity``
    seats (at most that many users on board, :mod:`._capacity`; None: unlimited). Deterministic for
    a given seed up to the time limit. Raises ValueError on
    a malformed matrix or when no sequence has finite cost.
    """
    t0 = time.perf_counter()
    d, n = _check(dist, n_users)
    if n <= 1:
        return _trivial(d, n, t0)
    solver = _BranchAndCut(d, n, cuts=cuts, seed=seed, t0=t0, progress=progress, families=families,
                           capacity=capacity)
    seq = _initial_tour(solver.dp, n, warm_start, seed, heuristic_effort, solver.seats)
    elapsed = time.perf_counter() - t0
    left = math.inf if time_limit is None else time_limit - elapsed
    res = solver.solve(seq, 1e20 if time_limit is None else left, node_limit)
    res.stats["time"] = time.perf_counter() - t0
    res.stats["time_heuristic"] = elapsed
    return res


def _trivial(d: np.ndarray, n: int, t0: float) -> SequencingResult:
    order = list(range(2 * n + 2))  # N <= 1: the only sequence
    cost = sequence_cost(d, order)
    if not math.isfinite(cost):
        raise ValueError("no sequence has finite cost (some spots are unreachable from others)")
    t = time.perf_counter() - t0
    return SequencingResult(order, cost, cost, True, "trivial", {"nodes": 0, "time": t}, [(t, cost, cost)])


def root_reduced_costs(dist: np.ndarray, n_users: int, *, time_limit: float, capacity: int | None = None,
                       seed: int = 0) -> tuple[ReducedCosts, list[int], dict]:
    """The root LP by the HiGHS cut-and-price loop (:mod:`._root_lp`, every default cut family)
    within ``time_limit`` seconds, as what it proves about every sequence within ``capacity``
    seats: its Lagrangian bound, less the float margin of :func:`_certify` (not rounded up to an
    integer: it is added to reduced costs), and its reduced costs clipped at 0
    (:class:`~.bounded_dp.ReducedCosts`, for :func:`~.bounded_dp.solve_sequence_bounded`). Also
    returns the best tour it saw (the insertion start or an LP rounding) and the loop's counters.
    Raises ValueError on a malformed matrix, RuntimeError without ``highspy`` or when no LP was
    solved in time."""
    if not _root_lp.available():
        raise RuntimeError("the root LP needs highspy (the [mip] extra)")
    t0 = time.perf_counter()
    d, n = _check(dist, n_users)
    solver = _BranchAndCut(d, n, cuts=True, seed=seed, t0=t0, progress=None, capacity=capacity, lp_root=True)
    seq = _initial_tour(solver.dp, n, None, seed, 0.0, solver.seats)
    root, best = solver.root_by_lp(seq, max(0.01, time_limit - (time.perf_counter() - t0)))
    if not math.isfinite(root.raw):
        raise RuntimeError(f"no root LP solved within {time_limit:g} s")
    reduced = np.full((solver.nv, solver.nv), np.inf)
    reduced[solver.tail, solver.head] = np.maximum(root.reduced, 0.0)
    bound = float(_certify(root.raw, False, solver.slack))
    info = {"bound": bound, "converged": root.converged, "rounds": root.rounds, "rows": len(root.rows),
            "seconds": time.perf_counter() - t0}
    return ReducedCosts(bound, reduced), [int(v) for v in best], info


def lower_bound(dist: np.ndarray, n_users: int, *, time_limit: float | None = 60.0, seed: int = 0) -> float:
    """A certified lower bound on the optimal sequence cost: the root LP with every cut family
    (no branching), within ``time_limit`` seconds."""
    return solve_branch_and_cut(dist, n_users, time_limit=time_limit, node_limit=1, seed=seed,
                                heuristic_effort=0.0).bound
