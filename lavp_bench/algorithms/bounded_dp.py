"""A bounded exact DP for the pickup-and-delivery TSP: only the states that can still beat a known tour.

The plain DP (:func:`lavp_bench.algorithms.sequencing.solve_sequence_dp`) fills all ``3^N x N``
labels ``(users' statuses, last user acted on)``. Most of them cannot lie on an optimal sequence.
:func:`solve_sequence_bounded` runs the same recursion forward, layer by layer (layer ``k`` =
``k`` events done), but keeps a label only when its cost so far plus an admissible lower bound on
its completion stays within an upper bound ``UB`` (the cost of a heuristic tour, or one the caller
passes). Labels live in per-layer arrays, those of a state next to each other (expanded together),
so memory follows the labels kept, not ``3^N``.

Exactness: a label on an optimal sequence has ``cost + bound <= optimum <= UB`` (the bound is a
lower bound on its true completion), so it is never pruned; the tolerance on the comparison only
keeps more. The result is the same optimum as the plain DP, capacity included (a label over the
seats is never created).

The completion bound of a label (statuses ``s``, standing at spot ``j``) is the largest of:

- **in-arcs**: every spot still to visit (and CP) is entered once, from a spot other than itself
  that can precede it (no pick-up straight after its own drop-off, CP only after a drop-off): the
  sum of those cheapest in-arcs;
- **out-arcs**: ``j`` and every spot still to visit but CP is left once: the sum of cheapest
  out-arcs (a pick-up not to CP);
- **sub-instance completions**: for a few subsets of at most ``table_users`` users, the exact
  cheapest completion of the sub-instance (only those users' remaining spots, from ``j`` to CP),
  tabulated by a backward DP over ``3^r x (2N+2)`` (under seats: the states within them) on the
  shortest-path closure of the matrix. On the closure, dropping spots never lengthens a route
  (triangle inequality), and no route on the matrix is shorter than on its closure, so the table
  is admissible even on a raw matrix that breaks the triangle inequality (classic instances).
  Tables are stored in float32, each entry rounded down: still admissible, in half the memory of
  float64.

Under seats (``capacity`` K) each table keeps within K seats (the full completion restricted to
the table's users does too), and at one seat the arcs and the left-out users' detours are those a
one-seat route can have (a pick-up straight to its own drop-off); the start tour is the seat-aware
search's. A table under binding seats is compact: rows only for the states within the seats
(``sum_k C(r, k) 2^(r-k)`` of the ``3^r``, reached through one rank shared by the tables), so
in the memory of 12 users densely it takes 14 at two seats and 13 at three (Boston N=20 at two
seats: 45 M labels to proof with 6 such tables of 14 users, 125 M with 10 dense ones of 12).

All three are additive or table look-ups, so a label's bound costs ``O(#tables)`` after the
``O(N)`` decoding of its state; a label's children are checked together, table by table, each
table read only for those the ones before left.

**Reduced costs** (``reduced``, :class:`ReducedCosts`): an LP relaxation with row duals ``y`` proves
``cost(seq) >= L + rc(seq)`` for every sequence, ``L`` its Lagrangian bound and ``rc >= 0`` the
reduced costs of the arcs. The kernel then runs a second bound set beside the matrix's: the
arc sums on ``rc`` against ``UB - L`` (no tables: on ``rc`` alone they add nothing to ``L``, as
``rc`` is 0 along the LP's support), while the matrix's set gets twice the tables
(:data:`_MAX_TABLES_REDUCED`). Each label keeps, per set, the least cost of the paths that reach
it (the matrix's with its predecessor, for the walk back), and is pruned when either set's cost
plus completion bound passes ``UB`` (less the set's constant). Each is a lower bound on every
sequence through the label, so an optimal sequence's labels still stay; with the second set the
labels are a subset of those without it. Its root bound is the LP's: 4.2-9.9 % below the
optimum (or the BKS) on Dumitrescu prob20e and N=25 and Euclidean N=20-25 draws, against 9.2-21.0 %
for the matrix's tables (``results/exact`` section 5c).

**Rounds below the tour** (with reduced costs): the same search with a threshold ``T`` below the
tour either finds a sequence of cost at most ``T`` (then the optimum, as every label of such a
sequence stays) or proves that none exists: every sequence costs more than ``T``. So the DP first
runs at thresholds rising from its root bound towards the tour (:func:`_next_fraction`), each a
certified lower bound once it completes, and where its time or label budget ends before the
tour's round, it reports the last of them (:class:`LabelBudgetExceeded`'s ``bound``). Lower
thresholds prune far more (Dumitrescu prob25a: 34 M labels halfway from the root to the tour,
1.0 G at nine tenths), so the bound it leaves comes cheap: on prob25a 2.6 % below the BKS within
`auto`'s 60 s, where before them branch-and-cut's, with the other half of the minute, was 6.9 %
(``results/exact`` section 3c).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit, objmode

from .sequencing import DEFAULT_MAX_USERS, seats_bind

__all__ = ["solve_sequence_bounded", "heuristic_tour", "capacity_ok", "BoundedStats", "LabelBudgetExceeded",
           "ReducedCosts",
           "BoundsTooWeak", "closure",
           "DEFAULT_TABLE_USERS", "WIDE_TABLE_USERS", "default_table_users", "seat_states", "table_row"]

#: Users per sub-instance completion table up to N=15, one more above (``3^r x (2N-r)`` entries:
#: 10 -> 59,049 rows, ~5 MB at N=15; 11 -> 177,147 rows, ~21 MB at N=20; float32).
DEFAULT_TABLE_USERS = 10
#: From this N the tables take 12 users without seats too: the labels grow faster with N than a
#: table's cost (3x per user, ~0.35 s per table at 12 users and N=20). Euclidean N=22 (seeds 0-1):
#: 19-27 M labels against 55-138 M with 11 users (2.8-2.9 s against 4.3-8.9 s); N=20-21: about as
#: many labels, ~1 s more to fill (``results/exact`` section 5b).
WIDE_TABLE_USERS = 22
#: From this N, with reduced costs, 13 users per table: their 6 tables take ~3-5 s to fill (~1.4 GB at
#: N=25) but cut the labels 3-5x (prob25e 55 M against 132 M with 12, Euclidean N=24 seed 1 47 M
#: against 242 M: 17.1 and 13.5 s to proof against ~20 and ~27 s).
REDUCED_WIDE_TABLE_USERS = 24
#: Most completion tables (each ~0.05 s to fill at 10 users, N=15, on the project's box) per order
#: of the users (:func:`_tables`). Under binding seats (above N=15 over two orders) the bounds are
#: weaker: 5 per order, or 3 where the compact tables (:func:`_seat_rank`) take at least 2 users
#: more than dense ones of as many rows (two and three seats at 12 users: 14 and 13). There 5 per
#: order cut the labels by 1.3-2.2x but not the seconds (Euclidean N=20 seeds 0-1 at K=2-3, Boston
#: and Paris N=20 at K=2: 2.9-17.7 s with 6 tables against 4.1-24.5 s with 10), while at four
#: seats (12 users either way) 6 tables left Paris N=20 (no corner cutting) unproven in `auto`'s
#: 30 s, where 10 proved it in 10.3 s. Memory per bound set: 10 tables within ``3^12`` rows at
#: N=20 are 0.6 GB (float32, 28 columns each), 0.8 GB at N=25 (38 columns).
_MAX_TABLES = 3
#: ... beside the reduced costs' arc sums (no binding seats): the matrix's set gets the tables of
#: both. Against 3 on the matrix and 3 on ``0.5 d + 0.5 rc`` (the bound set before), labels to
#: proof (one-off ``_kernel`` runs at ``d29f2eb`` on the project's 2-core box, the same tours, 12 users
#: at N=20-23, 13 at N=24-25): prob20e 23 -> 21 M,
#: Euclidean N=20-23 5.5-21 -> 2.6-14 M; prob25b over 600 M -> 198 M, prob25c 508 -> 235 M,
#: prob25e 55 -> 68 M, Euclidean N=24 seeds 0-1 371 / 47 -> 104 / 6.6 M, N=25 seeds 0-1 428 / over
#: 600 -> 200 / 407 M (9 tables: no better), in 0.3-1.0x the seconds (the least at N=24-25).
_MAX_TABLES_REDUCED = 6
_MAX_TABLES_SEATS = 5
_MAX_TABLES_COMPACT = 3
#: At most this many users more per compact table than the dense default: the rank (:func:`_seat_rank`,
#: int32 over all ``3^r`` states, 19 MB at 14 users) and the fill's scan of ``3^r`` states grow 3x per user.
_MAX_COMPACT_GAIN = 2
#: The start tour's search iterations per user: under seats above N=15 the short search stays 1-2 %
#: above the best tour known (Euclidean N=20, K=2-3), and every percent costs labels (~1.8x at K=3),
#: while the longer search (~1 s at N=20) is small beside the DP's seconds there. So too with
#: reduced costs (the cases the quick attempt left, 1.7-50 s): on Euclidean N=25 seed 1 the short
#: search stops 0.47 % above the optimum, which the long one finds (0.5 s): 407 M labels to proof
#: against 223 M (22.7 s against 14.3 s); on 17 other Euclidean and Dumitrescu N=20-25 instances it
#: gives the same tour or, on prob25b, one 1 lower (0.5-0.6 s at N=24-25, project's 2-core box).
_SEARCH_ITERATIONS = 50
_SEARCH_ITERATIONS_LONG = 1000
_EMPTY = np.int64(-1)
_CLOCK_EVERY = (1 << 20) - 1  # the kernel reads the clock every 2^20 labels (~0.1 s), where it has a deadline
_MIX = np.int64(0x9E3779B97F4A7C1)  # odd multiplier of the state hash (Fibonacci hashing)


@dataclass(frozen=True)
class ReducedCosts:
    """What an LP relaxation of the sequencing problem proves about every sequence within its seats:
    it costs at least ``bound`` plus the sum of ``reduced[u, v]`` over its arcs ``(u, v)``
    (``(2N+2, 2N+2)``, each ``>= 0``, ``inf`` where no sequence goes). For LP row duals ``y`` of
    the right signs, ``bound = b y + sum_a min(0, rc_a)`` over every arc and ``reduced = max(rc, 0)``
    (:func:`lavp_bench.algorithms.branch_cut.root_reduced_costs`)."""

    bound: float
    reduced: np.ndarray


class BoundedStats(dict):
    """What a bounded run did: ``labels`` kept (all layers), ``generated`` (before pruning and
    merging), ``upper_bound`` used, ``tables`` and their ``table_users``, ``root_bound`` (the bound
    at IS); with rounds below the tour, ``thresholds`` (each ``[T, labels generated, seconds]``)
    and ``bound``, the highest ``T`` (no sequence costs less)."""


def closure(d: np.ndarray, n: int) -> np.ndarray:
    """Shortest paths over ``d`` through pick-up and drop-off spots only (Floyd-Warshall over
    ``1..2N``): a route passes through no other spot between two of its visits (IS is left once
    and CP ends it; in classic instances arcs into and out of CP may cost 0). ``inf`` stays where
    no path exists."""
    c = np.array(d, dtype=np.float64)
    np.fill_diagonal(c, np.minimum(np.diag(c), 0.0))
    for k in range(1, 2 * n + 1):
        np.minimum(c, c[:, k:k + 1] + c[k:k + 1, :], out=c)
    return c


def _arc_bounds(d: np.ndarray, n: int, capacity: int | None = None) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """Per-user additive in/out-arc bounds by status (``(N, 3)`` each), CP's cheapest in-arc and
    each spot's cheapest out-arc (see the module docstring). With one seat (``capacity=1``) a
    pick-up is entered from IS or a drop-off and left to its own drop-off only, and a drop-off
    entered from its own pick-up only and left to a pick-up or CP (the load is 1 exactly between
    the two), so those arcs alone count."""
    size, cp = 2 * n + 2, 2 * n + 1
    one = capacity is not None and capacity <= 1
    inn = np.full(size, np.inf)
    out = np.full(size, np.inf)
    for v in range(1, size):
        for u in range(cp):  # CP precedes nothing, IS only a pick-up
            if u == v or (u == 0 and v > n) or (v <= n and u == v + n) or (v == cp and u <= n):
                continue
            if one and ((v <= n and 1 <= u <= n) or (n < v < cp and u != v - n)):
                continue
            inn[v] = min(inn[v], d[u, v])
    for u in range(1, cp):
        for v in range(1, size):
            if u == v or (u <= n and v == cp) or (u > n and v == u - n):
                continue
            if one and ((u <= n and v != u + n) or (u > n and n < v < cp)):
                continue
            out[u] = min(out[u], d[u, v])
    if not (np.isfinite(inn[1:]).all() and np.isfinite(out[1:cp]).all()):
        raise ValueError("no sequence has finite cost (a spot has no finite arc in or out)")
    a_in = np.zeros((n, 3))
    b_out = np.zeros((n, 3))
    for m in range(n):
        p, q = 1 + m, 1 + n + m
        a_in[m] = (inn[p] + inn[q], inn[q], 0.0)
        b_out[m] = (out[p] + out[q], out[q], 0.0)
    return a_in, b_out, float(inn[cp]), out


@njit(cache=True)
def _down32(x):  # pragma: no cover - compiled
    """The largest float32 at most ``x`` (float64)."""
    v = np.float32(x)
    if v > x:
        v = np.nextafter(v, np.float32(-np.inf))
    return v


@njit(cache=True)
def _completion_table(dct, n, users, r, cap, h, rank, ospot):  # pragma: no cover - compiled
    """Fills ``h`` (float32 ``(rows, 2N - r)``) with the cheapest completion on the closure (given
    transposed, ``dct[t, j] = dc[j, t]``) over the sub-instance ``users`` (statuses ``s`` in base 3
    over their positions) to CP, never more than ``cap`` of them on board (the full route's
    completion keeps within ``cap`` seats, so its restriction to these users does too: still a
    relaxation), from each spot a route can stand on in state ``s``: column ``c < len(ospot)`` is
    the spot ``ospot[c]`` of a user the table leaves out, column ``len(ospot) + i`` the spot of the
    table's user ``i`` where its last event was (its pick-up while on board, its drop-off once
    delivered; 0 while it waits, a column no route reads). ``row(s)`` is ``s`` (``rank`` empty:
    ``3^r`` rows) or ``rank[s]``, the states within the seats numbered in order
    (:func:`_seat_rank`; the others have no row). Each row is found in float64 and stored rounded
    down (:func:`_down32`), so every entry, built on rounded-down entries, stays at most the true
    value. A compact fill skips the states without a row before decoding them (Euclidean N=20, 14
    users at two seats: 0.24 s a table, not 0.40). (:func:`_tables` takes the dense layout only
    where the seats do not bind on the table; a dense ``h`` under binding seats keeps ``inf`` in
    the rows over them, which no route reaches and no label reads.)

    Why only the spots a route can stand on: a table user's pick-up and drop-off were two columns of
    which at most one is ever read, and none before its pick-up. That is 29-38 % less memory (N=15-25)
    in the same fill time (its successor reads dominate, not the columns); the outside users' spots
    stay a contiguous block (``go``), so their part of the row remains one vectorisable loop."""
    cp = 2 * n + 1
    no = ospot.shape[0]
    states = 3 ** r
    dense = rank.shape[0] == 0
    pw = np.empty(r, np.int64)
    p = 1
    for i in range(r):
        pw[i] = p
        p *= 3
    go = np.empty((2 * n + 2, no))  # go[t, c] = dc[ospot[c], t]: the outside block, contiguous per event
    for t in range(2 * n + 2):
        for c in range(no):
            go[t, c] = dct[t, ospot[c]]
    row = np.empty(no)
    trow = np.empty(r)  # the table users' part of the row, for the ``nt`` picked up so far
    dig = np.empty(r, np.int64)
    tl = np.empty(r, np.int64)  # those users' positions and spots
    tsp = np.empty(r, np.int64)
    last = states - 1 if dense else rank[states - 1]
    for c in range(no):
        h[last, c] = _down32(dct[cp, ospot[c]])
    for i in range(r):
        h[last, no + i] = _down32(dct[cp, 1 + n + users[i]])
    for s in range(states - 2, -1, -1):
        if not dense and rank[s] < 0:  # over the seats: no row (most states at two seats)
            continue
        onboard = 0
        nt = 0
        x = s
        for i in range(r):
            dig[i] = x % 3
            x //= 3
            if dig[i] == 1:
                onboard += 1
            if dig[i] != 0:
                tl[nt] = i
                tsp[nt] = 1 + users[i] if dig[i] == 1 else 1 + n + users[i]
                trow[nt] = np.inf
                nt += 1
        if onboard > cap:
            h[s, :] = np.inf
            continue
        for c in range(no):
            row[c] = np.inf
        for i in range(r):
            sti = dig[i]
            if sti == 2 or (sti == 0 and onboard >= cap):
                continue
            t = 1 + users[i] if sti == 0 else 1 + n + users[i]
            nxt = s + pw[i]
            val = np.float64(h[nxt if dense else rank[nxt], no + i])
            g = go[t]
            for c in range(no):
                row[c] = min(row[c], g[c] + val)
            col = dct[t]
            for q in range(nt):
                trow[q] = min(trow[q], col[tsp[q]] + val)
        at = s if dense else rank[s]
        for c in range(no):
            h[at, c] = _down32(row[c])
        for i in range(r):
            h[at, no + i] = 0.0
        for q in range(nt):
            h[at, no + tl[q]] = _down32(trow[q])


def seat_states(r: int, cap: int) -> int:
    """How many statuses of ``r`` users keep at most ``cap`` of them on board:
    ``sum_k C(r, k) 2^(r-k)`` over ``k <= cap`` (``3^r`` when ``cap >= r``)."""
    return sum(math.comb(r, k) * 2 ** (r - k) for k in range(min(r, cap) + 1))


def _compact_gain(r: int, cap: int) -> int:
    """How many more users a compact table of ``r`` users within ``cap`` seats has than a dense
    table with no more rows (0 where the seats do not bind on them)."""
    rows, dense = seat_states(r, cap), 0
    while 3 ** (dense + 1) <= rows:
        dense += 1
    return r - dense


def _seat_rank(r: int, cap: int) -> np.ndarray:
    """The row of each of the ``3^r`` statuses of a table's users in a compact table: the states
    with at most ``cap`` on board numbered in order, ``-1`` for the others (int32); empty where
    the seats do not bind on ``r`` users (the dense layout, row = state). At two seats and 14
    users 503,808 of 4,782,969 states are within them: the same memory as 12 users densely."""
    if cap >= r:
        return np.zeros(0, np.int32)
    ones = np.zeros(1, np.int8)  # users on board in each state, built digit by digit
    for _ in range(r):
        ones = np.concatenate([ones, ones + 1, ones])
    ok = ones <= cap
    rank = np.full(ones.shape[0], -1, np.int32)
    rank[ok] = np.arange(int(ok.sum()), dtype=np.int32)
    return rank


@njit(cache=True)
def _slot(key, hcap):  # pragma: no cover - compiled
    x = key * _MIX
    return (x ^ (x >> 29)) & (hcap - 1)


@njit(cache=True)
def _grow_f(a, k):  # pragma: no cover - compiled
    b = np.empty(max(2 * len(a), k), a.dtype)
    b[:len(a)] = a
    return b


@njit(cache=True)
def _grow_rows(a, k):  # pragma: no cover - compiled
    b = np.empty((max(2 * a.shape[0], k), a.shape[1]), a.dtype)
    b[:a.shape[0]] = a
    return b


@njit(cache=True)
def _group_by_state(keys, k):  # pragma: no cover - compiled
    """The order that puts the first ``k`` labels of a layer with equal states (``keys``) next to
    each other: the states in the order first met, each one's labels in their own order (a
    counting sort over a hash of the states, linear in ``k``)."""
    hcap = 1 << 4
    while hcap < 2 * k:
        hcap <<= 1
    hkeys = np.full(hcap, _EMPTY, np.int64)
    hval = np.empty(hcap, np.int64)
    gid = np.empty(k, np.int64)
    count = np.zeros(k + 1, np.int64)
    groups = 0
    for q in range(k):
        key = keys[q]
        h = _slot(key, hcap)
        while hkeys[h] != _EMPTY and hkeys[h] != key:
            h = (h + 1) & (hcap - 1)
        if hkeys[h] == _EMPTY:
            hkeys[h] = key
            hval[h] = groups
            groups += 1
        gid[q] = hval[h]
        count[hval[h] + 1] += 1
    for g in range(groups):
        count[g + 1] += count[g]
    perm = np.empty(k, np.int64)
    for q in range(k):
        perm[count[gid[q]]] = q
        count[gid[q]] += 1
    return perm


@njit(cache=True)
def _label_sums(st, n, bnd, tidx, tsum):  # pragma: no cover - compiled
    """A label's additive in/out-arc sums over its users' statuses ``st`` and, per completion
    table, its row index and the detour terms of the users the table leaves out (``tidx``,
    ``tsum``, filled in place), under the bound set ``bnd`` (:func:`_bound_set`)."""
    a_in, b_out, in_cp, tpos, tpw, tadd = bnd[0], bnd[1], bnd[2], bnd[5], bnd[6], bnd[7]
    in_s = in_cp
    out_s = 0.0
    for m in range(n):
        in_s += a_in[m, st[m]]
        out_s += b_out[m, st[m]]
    for t in range(tpos.shape[0]):
        idx = 0
        add = 0.0
        for m in range(n):
            if tpos[t, m] >= 0:
                idx += st[m] * tpw[t, tpos[t, m]]
            else:
                add += tadd[t, m, st[m]]
        tidx[t] = idx
        tsum[t] = add
    return in_s, out_s


@njit(cache=True)
def _arc_step(m, sm, tgt, in_s, out_s, bnd):  # pragma: no cover - compiled
    """The additive part of the completion bound after user ``m`` (status ``sm``) moves on to spot
    ``tgt``: the larger of the in-arc and the out-arc sums (module docstring)."""
    a_in, b_out, _, out_min = bnd[0], bnd[1], bnd[2], bnd[3]
    return max(in_s - a_in[m, sm] + a_in[m, sm + 1], out_s - b_out[m, sm] + b_out[m, sm + 1] + out_min[tgt])


@njit(cache=True)
def _table_pass(t, bnd, tidx_t, tsum_t, st, ctg, cc, clb, alive, n_alive, thr):  # pragma: no cover - compiled
    """One completion table ``t`` of a bound set read for every child still ``alive`` (the first
    ``n_alive`` entries: the children's users, which index their spots ``ctg``, costs ``cc`` and
    bounds ``clb``, raised in place). Keeps the children whose cost plus bound stays within ``thr``
    at the front of ``alive``; returns how many.

    Why one table for all of a label's children, not one child's tables after another's: the reads
    (``3^r x (2N-r)`` entries, fewer under seats, up to ~240 MB a table, so mostly cache misses) no
    longer wait on each other's outcome. The same labels in 5-30 % less time (prob20e, Euclidean
    N=24 with 13-user tables, Berlin N=20 at two seats; a noisy shared box)."""
    tables, tpos, tpw, tadd, rank, tcol = bnd[4], bnd[5], bnd[6], bnd[7], bnd[8], bnd[9]
    dense = rank.shape[0] == 0
    kept = 0
    for q in range(n_alive):
        m = alive[q]
        sm = st[m]
        idx = tidx_t
        if tpos[t, m] >= 0:
            idx += tpw[t, tpos[t, m]]
        if not dense:
            idx = rank[idx]
        v = tables[t, idx, tcol[t, ctg[m]]] + tsum_t - tadd[t, m, sm] + tadd[t, m, sm + 1]
        if v > clb[m]:
            clb[m] = v
        if cc[m] + clb[m] <= thr:
            alive[kept] = m
            kept += 1
    return kept


@njit(cache=True)
def _kernel(n, cap, ub, costs, base, bsets, order, max_gen, deadline):  # pragma: no cover - compiled
    """The bounded forward DP. Returns (completed, best cost, the final label's index, labels kept,
    labels generated, the flat ``last user`` and ``predecessor`` arrays and their layer offsets);
    ``completed`` is False when more than ``max_gen`` labels were generated or the clock
    (``time.perf_counter``, read every :data:`_CLOCK_EVERY` labels) passed ``deadline`` (then
    nothing else holds).

    ``costs[b]`` (``(B, 2N+2, 2N+2)``) are the arc costs of bound set ``b``, ``base[b]`` its constant
    and ``bsets[b]`` its arc sums and tables (:func:`_bound_set`); set 0 is the matrix itself (base
    0), the others reduced costs (:class:`ReducedCosts`). Each label keeps, per set, the least cost
    of the paths that reach it in that set's costs (set 0: the label's cost, with its predecessor);
    it is kept when, for every set, that cost plus the set's completion bound stays within
    ``ub - base[b]``: each set's sum is a lower bound on every sequence through the label. The
    tables are read set by set in ``order`` (which prunes does not change what is kept, only the
    reads).

    A layer's labels are expanded one state at a time (its labels are kept next to each other,
    :func:`_group_by_state`): a child's bound depends on the state and the user acted on, not on
    the label's last spot, so the group's labels share its decoding, arc sums and table reads, and
    each child ``(state + 3^m, m)`` comes from this one group (nothing to merge in a hash). The
    labels kept, their costs and the counts are the same as expanding label by label, in 0.57-0.86x
    the time (1.5-1.7 labels a state: Euclidean N=22-24 with reduced costs, Euclidean and city N=20
    at two and three seats; 0.86x where the start tour and the tables take most of a 1.7 s run;
    one-off runs on the project's 2-core box)."""
    cp = 2 * n + 1
    n_sets = costs.shape[0]
    pow3 = np.empty(n, np.int64)
    p = 1
    for m in range(n):
        pow3[m] = p
        p *= 3
    thresh = ub + 1e-9 * max(1.0, abs(ub)) if np.isfinite(ub) else np.inf
    thr = np.empty(n_sets)
    for b in range(n_sets):
        thr[b] = thresh - base[b]
    # every layer's labels: last user (int8) and predecessor index in the previous layer (int32);
    # layer 0 holds IS alone (a placeholder entry)
    all_m = np.zeros(1 << 16, np.int8)
    all_pred = np.full(1 << 16, -1, np.int32)
    start = np.zeros(2 * n + 2, np.int64)
    cur_s = np.zeros(1, np.int64)
    cur_c = np.zeros((1, n_sets), np.float64)
    n_cur = 1
    total = 1
    start[1] = 1
    generated = 0
    st = np.empty(n, np.int64)
    n_tab = 1
    for b in range(n_sets):
        n_tab = max(n_tab, bsets[b][4].shape[0])
    tidx = np.empty((n_sets, n_tab), np.int64)
    tsum = np.zeros((n_sets, n_tab))
    in_s = np.empty(n_sets)
    out_s = np.empty(n_sets)
    c = np.empty(n_sets)
    # one label's children, indexed by user: costs and bounds per set, spot; ``alive``: those left
    cc = np.empty((n_sets, n))
    clb = np.empty((n_sets, n))
    ctg = np.empty(n, np.int64)
    alive = np.empty(n, np.int64)
    first = np.zeros(n_sets, np.int64)  # per set, the table that pruned last (:func:`_table_pass`)
    gsp = np.empty(n + 1, np.int64)  # the spots of one group's labels (at most one label per last user)
    cmin = np.empty(n_sets)
    next_clock = _CLOCK_EVERY + 1
    for k in range(2 * n):
        size = max(16, n_cur)
        nxt_s = np.empty(size, np.int64)
        nxt_c = np.empty((size, n_sets), np.float64)
        nxt_m = np.empty(size, np.int8)
        nxt_p = np.empty(size, np.int32)
        n_nxt = 0
        base_k = start[k]
        last = k == 2 * n - 1  # the next event is the last: the completion is the arc to CP
        g0 = 0
        while g0 < n_cur:  # one group at a time: the labels of one state, next to each other (_group_by_state)
            s = cur_s[g0]
            g1 = g0 + 1
            while g1 < n_cur and cur_s[g1] == s:
                g1 += 1
            x = s
            onboard = 0
            for m in range(n):
                st[m] = x % 3
                x //= 3
                if st[m] == 1:
                    onboard += 1
            for i in range(g0, g1):
                if k == 0:
                    gsp[i - g0] = 0
                else:
                    mi = all_m[base_k + i]
                    gsp[i - g0] = 1 + mi if st[mi] == 1 else 1 + n + mi
            for b in range(n_sets):
                in_s[b], out_s[b] = _label_sums(st, n, bsets[b], tidx[b], tsum[b])
            n_alive = 0  # the children that pass the arc and the additive bounds of every set
            for m in range(n):
                sm = st[m]
                if sm == 2 or (sm == 0 and onboard >= cap):
                    continue
                tgt = 1 + m if sm == 0 else 1 + n + m
                generated += g1 - g0  # one child per label, as each label had them
                if generated > max_gen:
                    return False, np.inf, -1, total, generated, all_m[:0], all_pred[:0], start
                if generated >= next_clock:
                    next_clock = generated + _CLOCK_EVERY + 1
                    if deadline < np.inf:
                        with objmode(now="float64"):
                            now = time.perf_counter()
                        if now > deadline:
                            return False, np.inf, -1, total, generated, all_m[:0], all_pred[:0], start
                keep = True
                for b in range(n_sets):  # the group's cheapest arrival, then the additive bounds
                    v = np.inf
                    for i in range(g0, g1):
                        w = cur_c[i, b] + costs[b, gsp[i - g0], tgt]
                        if w < v:
                            v = w
                    cc[b, m] = v
                    if not v <= thr[b]:
                        keep = False
                        break
                if not keep:
                    continue
                for b in range(n_sets):
                    clb[b, m] = costs[b, tgt, cp] if last else _arc_step(m, sm, tgt, in_s[b], out_s[b], bsets[b])
                    if not cc[b, m] + clb[b, m] <= thr[b]:
                        keep = False
                        break
                if keep:
                    ctg[m] = tgt
                    alive[n_alive] = m
                    n_alive += 1
            if not last:  # then the tables, each read for all the children left at once
                for b in order:
                    n_tb = bsets[b][4].shape[0]
                    f0 = first[b]
                    for q in range(n_tb):
                        if n_alive == 0:
                            break
                        t = f0 + q
                        if t >= n_tb:
                            t -= n_tb
                        kept = _table_pass(t, bsets[b], tidx[b, t], tsum[b, t], st, ctg, cc[b], clb[b],
                                           alive, n_alive, thr[b])
                        if kept < n_alive:
                            first[b] = t  # neighbouring labels tend to be pruned by the same table
                        n_alive = kept
            for q in range(n_alive):
                m = alive[q]
                tgt = ctg[m]
                # the child of each of the group's labels that every set keeps; per set the least cost
                # of those, the matrix's with its label as predecessor (as if each were merged in turn)
                pred = -1
                for b in range(n_sets):
                    cmin[b] = np.inf
                for i in range(g0, g1):
                    ok = True
                    for b in range(n_sets):
                        c[b] = cur_c[i, b] + costs[b, gsp[i - g0], tgt]
                        if not c[b] + clb[b, m] <= thr[b]:
                            ok = False
                            break
                    if not ok:
                        continue
                    if c[0] < cmin[0]:
                        cmin[0] = c[0]
                        pred = i
                    for b in range(1, n_sets):
                        if c[b] < cmin[b]:
                            cmin[b] = c[b]
                if pred < 0:  # each set's cheapest arrival came from a label another set prunes
                    continue
                if n_nxt == len(nxt_s):
                    nxt_s = _grow_f(nxt_s, n_nxt + 1)
                    nxt_c = _grow_rows(nxt_c, n_nxt + 1)
                    nxt_m = _grow_f(nxt_m, n_nxt + 1)
                    nxt_p = _grow_f(nxt_p, n_nxt + 1)
                nxt_s[n_nxt] = s + pow3[m]  # (state, m) comes from this group alone: no merging
                nxt_c[n_nxt, :] = cmin
                nxt_m[n_nxt] = m
                nxt_p[n_nxt] = pred
                n_nxt += 1
            g0 = g1
        perm = _group_by_state(nxt_s, n_nxt)
        if total + n_nxt > len(all_m):
            all_m = _grow_f(all_m, total + n_nxt)
            all_pred = _grow_f(all_pred, total + n_nxt)
        all_m[total:total + n_nxt] = nxt_m[perm]
        all_pred[total:total + n_nxt] = nxt_p[perm]
        total += n_nxt
        start[k + 2] = total
        cur_s = nxt_s[perm]
        cur_c = nxt_c[perm]
        n_cur = n_nxt
        if n_cur == 0:
            break
    best = np.inf
    best_i = -1
    if n_cur > 0 and start[2 * n] < start[2 * n + 1]:
        base_k = start[2 * n]
        for i in range(n_cur):
            v = cur_c[i, 0] + costs[0, 1 + n + all_m[base_k + i], cp]
            if v < best:
                best = v
                best_i = i
    return True, best, best_i, total - 1, generated, all_m[:total], all_pred[:total], start


def _detours(dc: np.ndarray, n: int, capacity: int | None = None) -> np.ndarray:
    """Each user's cheapest detour on the closure ``dc`` by status (``(N, 3)``: not picked up, on
    board, delivered), what taking its remaining spots out of a route saves at least.

    In general, pick-ups are taken out before drop-offs, each saving ``dc[a, x] + dc[x, b] -
    dc[a, b]`` over the neighbours ``a, b`` it can have then (a pick-up: not after its drop-off,
    not before CP; a drop-off: not before its pick-up). With one seat a user's pick-up and drop-off
    are adjacent (``a`` a drop-off, ``b`` a pick-up or CP; on board, ``a`` is its own pick-up, where
    the route stands), users are taken out whole, and what remains keeps one seat.
    """
    size, cp = 2 * n + 2, 2 * n + 1
    out = np.zeros((n, 3))

    def cheapest(cost: np.ndarray) -> float:
        cost = np.where(np.isfinite(cost), cost, np.inf)  # nan (inf - inf): no bound from it
        return max(0.0, float(cost.min())) if cost.size and np.isfinite(cost).any() else 0.0

    with np.errstate(invalid="ignore"):
        if capacity is not None and capacity <= 1:
            drops, picks = np.arange(n + 1, cp), np.append(np.arange(1, n + 1), cp)
            for u in range(n):
                p, q = 1 + u, 1 + n + u
                a, b = drops[drops != q], picks[picks != p]
                block = dc[a, p][:, None] + dc[p, q] + dc[q, b][None, :] - dc[np.ix_(a, b)]
                out[u] = (cheapest(block), cheapest(dc[p, q] + dc[q, b] - dc[p, b]), 0.0)
            return out
        det = np.zeros(size)
        for x in range(1, cp):
            pre = np.ones(size, bool)
            suc = np.ones(size, bool)
            pre[[0, x, cp]] = False
            suc[[0, x]] = False
            if x <= n:
                pre[x + n] = False
                suc[cp] = False
            else:
                suc[x - n] = False
            a, b = np.flatnonzero(pre), np.flatnonzero(suc)
            cost = dc[a, x][:, None] + dc[x, b][None, :] - dc[np.ix_(a, b)]
            cost[a[:, None] == b[None, :]] = np.inf
            det[x] = cheapest(cost)
    out[:, 0] = det[1:n + 1] + det[n + 1:cp]
    out[:, 1] = det[n + 1:cp]
    return out


def _tables(d: np.ndarray, n: int, table_users: int, order: list[int] | None = None,
            capacity: int | None = None, per_order: int | None = None) -> tuple[np.ndarray, ...]:
    """Sub-instance completion tables, ``per_order`` of them (None: :data:`_MAX_TABLES`, more under
    binding seats) each leaving out ``N - table_users`` users spread evenly over
    ``order`` (the users by their pick-up in a good tour; None: by index), each table shifted
    against the others (under binding seats, above N=15, as many more spread over the users by index),
    each within ``capacity`` seats (None: unlimited); their users' positions
    (``-1``: not in the table), the powers of 3 per position, each table's additive detour terms
    ``(T, N, 3)`` for the users it leaves out and the rows of the states (:func:`_seat_rank`: empty
    without binding seats, where a state is its own row; under them only the states within the
    seats have a row, all the tables' the same) and each table's column of each spot (``(T, 2N+2)``,
    :func:`_completion_table`; ``-1`` at IS and CP, where no table is read).

    Why spread: users next to each other in a tour are near each other, and leaving out a whole
    neighbourhood loses its whole cost (Euclidean N=20: 6-11x more labels than spread).
    """
    r = min(n, table_users)
    if r <= 0:
        return (np.zeros((0, 1, 2 * n), np.float32), np.full((0, n), -1, np.int64), np.ones((0, 1), np.int64),
                np.zeros((0, n, 3)), np.zeros(0, np.int32), np.full((0, 2 * n + 2), -1, np.int64))
    drop = n - r
    seats = seats_bind(capacity, n)
    cap = r if capacity is None else min(int(capacity), r)
    if per_order is None:
        per_order = (_MAX_TABLES if not seats else _MAX_TABLES_COMPACT if _compact_gain(r, cap) >= 2
                     else _MAX_TABLES_SEATS)
    count = min(per_order, n) if drop else 1
    orders = [list(range(n)) if order is None else list(order)]
    if seats and order is not None and n > DEFAULT_MAX_USERS:  # neither order wins everywhere under seats, both
        orders.append(list(range(n)))  # together halve the labels again (Euclidean N=20, K=1-4)
    blocks: list[list[int]] = []
    for o in orders:
        for t in range(count):
            block = sorted({o[min(n - 1, int((j + t / count) * n / drop))] for j in range(drop)})
            if block not in blocks:
                blocks.append(block)
    dc = closure(d, n)
    det = _detours(dc, n, capacity)
    dct = np.ascontiguousarray(dc.T)
    rank = _seat_rank(r, cap)
    # float32, rounded down: half the memory and cache misses of float64, and still admissible
    rows = 3 ** r if rank.shape[0] == 0 else int(rank.max()) + 1  # the kernels write every row the rank names
    tabs = np.empty((len(blocks), rows, 2 * n - r), np.float32)
    # Touched in order before the fills, which write each table from its last row back: then
    # every page comes in before a fill needs its cache (Euclidean N=24, 6 tables of 13 users, 1.3 GB:
    # 2.1-2.2 s against 2.9-4.6 s to build them, paired one-off runs on the project's 2-core box).
    tabs.fill(np.inf)
    tpos = np.full((len(blocks), n), -1, np.int64)
    tadd = np.zeros((len(blocks), n, 3))
    tcol = np.full((len(blocks), 2 * n + 2), -1, np.int64)  # IS and CP: no column (no label stands there)
    for t, block in enumerate(blocks):
        users = np.array([u for u in range(n) if u not in block], dtype=np.int64)
        ospot = np.array([v for u in block for v in (1 + u, 1 + n + u)], dtype=np.int64)
        tpos[t, users] = np.arange(r)
        tcol[t, ospot] = np.arange(len(ospot))
        tcol[t, 1 + users] = tcol[t, 1 + n + users] = len(ospot) + np.arange(r)
        for u in block:
            tadd[t, u] = det[u]
        _completion_table(dct, n, users, r, cap, tabs[t], rank, ospot)
    tpw = np.tile(3 ** np.arange(r, dtype=np.int64), (len(blocks), 1))
    return tabs, tpos, tpw, tadd, rank, tcol


def _bound_set(c: np.ndarray, n: int, table_users: int, order: list[int] | None,
               capacity: int | None, per_order: int | None = None) -> tuple[Any, ...]:
    """One bound set of the kernel on arc costs ``c``: the arc sums (:func:`_arc_bounds`) and the
    completion tables (:func:`_tables`)."""
    return (*_arc_bounds(c, n, capacity), *_tables(c, n, table_users, order, capacity, per_order))


def table_row(state: int, rank: np.ndarray) -> int:
    """The row of a table's state (base 3 over its users' positions): the state itself in the dense
    layout (``rank`` empty), else its rank among the states within the seats (:func:`_seat_rank`)."""
    if rank.shape[0] == 0:
        return int(state)
    row = int(rank[state])
    if row < 0:
        raise ValueError(f"state {state} has more users on board than the table's seats")
    return row


def default_table_users(n: int, capacity: int | None = None, reduced: bool = False) -> int:
    """Users per completion table for ``n`` users: :data:`DEFAULT_TABLE_USERS` up to N=15, one
    more above, where the tables pay for their ~3x cost, and one more again under binding seats,
    where the bounds are weaker, from :data:`WIDE_TABLE_USERS` users on, or with ``reduced`` costs
    (their tables see more: prob20e 23 M labels with 12 users, 62 M with 11); with them from
    :data:`REDUCED_WIDE_TABLE_USERS` on, one more still. Under binding seats (the DP's range
    included), then, as many users as fit in the rows of that many without seats, at most
    :data:`_MAX_COMPACT_GAIN` more: a compact table only has rows for the states within the seats
    (:func:`_seat_rank`; 12 users -> 14 at one and two seats, 13 at three, 10 -> 12 / 11 / 11)."""
    if n <= DEFAULT_MAX_USERS:  # the plain DP's range
        r = DEFAULT_TABLE_USERS
    elif reduced and n >= REDUCED_WIDE_TABLE_USERS:
        r = DEFAULT_TABLE_USERS + 3
    else:
        r = DEFAULT_TABLE_USERS + 1 + (seats_bind(capacity, n) or n >= WIDE_TABLE_USERS or reduced)
    if capacity is not None and seats_bind(capacity, n):
        budget, most = 3 ** r, r + _MAX_COMPACT_GAIN
        while r < min(n, most) and seat_states(r + 1, capacity) <= budget:
            r += 1
    return r


def _root_bound(d: np.ndarray, n: int, a_in: np.ndarray, in_cp: float, tables: np.ndarray, tpos: np.ndarray,
                tadd: np.ndarray, rank: np.ndarray, tcol: np.ndarray) -> float:
    """The bound at IS: the cheapest first pick-up plus the best bound after it (the detours assume
    a route that has left IS, so the tables are read after the first step, as the DP does)."""
    best = math.inf
    in_all = in_cp + float(a_in[:, 0].sum())
    for m in range(n):
        lb = in_all - a_in[m, 0] + a_in[m, 1]
        for t in range(tables.shape[0]):
            idx = table_row(3 ** int(tpos[t, m]) if tpos[t, m] >= 0 else 0, rank)
            lb = max(lb, float(tables[t, idx, tcol[t, 1 + m]] + tadd[t, :, 0].sum() - tadd[t, m, 0] + tadd[t, m, 1]))
        best = min(best, float(d[0, 1 + m]) + lb)
    return best


class LabelBudgetExceeded(RuntimeError):
    """The bounded DP gave up: it generated more labels than its budget allowed (``max_generated``)
    or ran past its ``time_limit``.
    ``upper_bound`` and ``root_bound``: the bounds it searched between; ``bound``: the lower bound
    it proved (the root bound, or the highest threshold a completed round found no sequence under:
    :func:`solve_sequence_bounded`); ``tour``: its heuristic tour (a valid sequence within the
    seats, for a caller to start from; None with a given bound)."""

    def __init__(self, message: str, *, upper_bound: float, root_bound: float, tour: list[int] | None = None,
                 bound: float | None = None) -> None:
        super().__init__(message)
        self.upper_bound, self.root_bound, self.tour = float(upper_bound), float(root_bound), tour
        self.bound = self.root_bound if bound is None else max(self.root_bound, float(bound))


class BoundsTooWeak(LabelBudgetExceeded):
    """The bounded DP gave up before its search: its root bound lay further below the heuristic
    tour than ``max_root_gap`` allows."""


def capacity_ok(seq: list[int], n: int, capacity: int | None) -> bool:
    """True when no point of ``seq`` has more than ``capacity`` users on board (None: always)."""
    if capacity is None:
        return True
    on = 0
    for s in seq:
        if 1 <= s <= n:
            on += 1
            if on > capacity:
                return False
        elif n < s <= 2 * n:
            on -= 1
    return True


def heuristic_tour(dist: np.ndarray, n: int, *, capacity: int | None = None, seed: int = 0,
                   long: bool = False) -> tuple[float, list[int]]:
    """A good feasible tour for the upper bound: the ruin-and-recreate search
    (:func:`lavp_bench.algorithms.pdtsp_search.search`, within ``capacity`` seats, ``50 N``
    iterations, ``1000 N`` where ``long`` or under binding seats above N=15; reproducible for a
    seed), or, where its tour has no finite cost, the users one at a time in that tour's order
    (always within one seat). ``(inf, [])`` when neither has finite cost."""
    from .pdtsp_search import search
    from .sequencing import sequence_cost

    if n == 0:
        return float(dist[0, 1]), [0, 1]
    long = long or (seats_bind(capacity, n) and n > DEFAULT_MAX_USERS)
    res = search(dist, n, time_limit=math.inf, seed=seed, capacity=capacity,
                 iterations=(_SEARCH_ITERATIONS_LONG if long else _SEARCH_ITERATIONS) * n)
    seq = [int(v) for v in res.seq]
    if capacity_ok(seq, n, capacity) and np.isfinite(res.cost):
        return float(res.cost), seq
    one = [0, *(v for u in seq if 1 <= u <= n for v in (u, u + n)), 2 * n + 1]
    cost = sequence_cost(dist, one)
    return (cost, one) if np.isfinite(cost) else (math.inf, [])


#: With reduced costs the DP first runs below its tour, at thresholds ``T = root + f (tour - root)``
#: rising from this ``f``: a round that completes without a sequence proves every sequence costs
#: more than ``T``, a certified bound, and the labels grow ~2x per tenth of ``f`` (Dumitrescu
#: prob25a: 4.1 M labels at ``f = 0.3``, 34 M at 0.5, 200 M at 0.7, 1.0 G at 0.9, where the bound is
#: 0.99 % below the BKS after 45 s, while branch-and-cut's after half of `auto`'s 60 s was 6.9 %
#: at ``63444d8``; one-off runs at
#: ``6e8cdee``, the project's 2-core box). So where the DP cannot prove within its time it still
#: leaves a bound, at the cost of the rounds before the last (:func:`_next_fraction`).
_FIRST_FRACTION = 0.3
#: Labels per tenth of ``f`` assumed until two rounds measured it (the runs above: 1.8-2.5x).
_GROWTH_PER_TENTH = 2.2
#: Each round below the tour aims at this many times the labels of the one before (so the rounds
#: before the last cost about a seventh of it), at most two thirds of what the time and budget left
#: allow (so that it completes: the label rate falls as the rounds grow), unless the tour's round is
#: predicted to fit in :data:`_JUMP_SHARE` of that: then the next round is the tour's, the proof.
_ROUND_GROWTH = 8.0
#: A tour's round that fails leaves only the bound before it (Euclidean N=24 seed 3 in `auto`'s 60 s:
#: 4.7 % where rounds below the tour left 1.4 %), so it is tried only with room to spare.
_JUMP_SHARE = 0.75


def _next_fraction(history: list[tuple[float, int, float]], labels_left: float, seconds_left: float) -> float:
    """The next threshold's ``f`` after the rounds below the tour ``history`` (each ``(f, labels
    generated, seconds)``), within ``labels_left`` and ``seconds_left``: the labels are modelled as
    ``g exp(a f)``, ``a`` from the last two rounds (:data:`_GROWTH_PER_TENTH` before), the label rate
    from the last; 1.0 (the tour) when its round is predicted to fit :data:`_JUMP_SHARE` of what is
    left, else (after one round) a tenth more, or (after more) :data:`_ROUND_GROWTH` times the last
    round's labels, at most two thirds of what is left (at least 1.5 times)."""
    f, g, sec = history[-1]
    a = 10.0 * math.log(_GROWTH_PER_TENTH)
    if len(history) >= 2:
        f0, g0, _ = history[-2]
        if g > g0 > 0 and f > f0:
            a = min(40.0, max(2.0, math.log(g / g0) / (f - f0)))
    g = max(g, 1)
    rate = g / max(sec, 1e-3)
    affordable = min(labels_left, rate * seconds_left if math.isfinite(seconds_left) else math.inf)
    if g * math.exp(a * (1.0 - f)) <= _JUMP_SHARE * affordable:
        return 1.0
    if len(history) < 2:  # a tenth more first, to measure the growth (prob25d: 51 M labels at 0.3, 459 M at 0.5)
        return min(1.0, f + 0.1)
    return min(1.0, f + math.log(max(1.5, min(_ROUND_GROWTH, affordable / (1.5 * g)))) / a)


def solve_sequence_bounded(dist: np.ndarray, n_users: int, *, upper_bound: float | None = None,
                           capacity: int | None = None, table_users: int | None = None,
                           max_generated: int | None = None, max_root_gap: float | None = None,
                           time_limit: float | None = None, reduced: ReducedCosts | None = None,
                           seed: int = 0) -> tuple[float, list[int], BoundedStats]:
    """The optimal sequence for ``dist`` (spot index convention, as
    :func:`lavp_bench.algorithms.sequencing.solve_sequence_dp`), by the bounded DP.

    ``upper_bound``: the cost of some feasible sequence (respecting ``capacity``), or larger; the
    tighter, the fewer labels. None: :func:`heuristic_tour`'s (``seed``; its long search with
    ``reduced``); when that tour is far
    above the root bound (a capacity instance), the DP first runs with upper bounds rising from
    the root bound (``1.02x, 1.05x, 1.1x, ...``) and stops at the first that holds a sequence: the
    optimum, as every label of an optimal sequence stays under any bound above it. A given bound
    below the optimum is a caller's error: ValueError. ``capacity``: seats (None: unlimited).
    ``table_users``: users per completion table (0: only the arc bounds; None:
    :func:`default_table_users`). ``max_generated``: raise
    :class:`LabelBudgetExceeded` once more labels than this were generated (over all rounds; None:
    no limit), so a caller can fall back to the plain DP where the bounds are weak. ``max_root_gap``:
    raise :class:`BoundsTooWeak` at once when the heuristic tour (not a given or rising bound) lies
    more than this share above the root bound, ``(tour - root) / tour``: the labels grow with that
    gap, so a caller can skip a search that would give up (None: always search). ``time_limit``:
    raise :class:`LabelBudgetExceeded` once this many seconds have passed since the call (checked
    every ~10^6 labels; None: no limit), so a caller can keep the rest of its time. ``reduced``:
    an LP relaxation's Lagrangian bound and reduced costs (:class:`ReducedCosts`, within the same
    seats), a second bound set beside the matrix's; from its own tour the DP then first runs at
    thresholds below it (module docstring), and a :class:`LabelBudgetExceeded` carries the bound
    they proved. Returns ``(cost, seq, stats)``, ``cost`` the exact float64 cost of ``seq``. Raises ValueError
    on a malformed matrix or when no sequence has finite cost.
    """
    from .sequencing import _check_matrix, sequence_cost  # the one matrix check of this layer

    deadline = math.inf if time_limit is None else time.perf_counter() + float(time_limit)
    d, n = _check_matrix(dist, n_users)
    if capacity is not None and (isinstance(capacity, bool) or not isinstance(capacity, (int, np.integer))
                                 or capacity < 1):
        raise ValueError(f"capacity must be an integer >= 1 or None, got {capacity!r}")
    if n == 0:
        if not np.isfinite(d[0, 1]):
            raise ValueError("no sequence has finite cost: CP is unreachable from IS")
        return float(d[0, 1]), [0, 1], BoundedStats(labels=0, generated=0, upper_bound=float(d[0, 1]), tables=0,
                                                     table_users=0, root_bound=float(d[0, 1]), rounds=0)
    if reduced is not None:
        r = np.asarray(reduced.reduced)
        if r.shape != d.shape or np.isnan(r).any() or (r < 0).any() or not math.isfinite(reduced.bound):
            raise ValueError(f"reduced costs must be a {d.shape} matrix of values >= 0 (inf allowed) with a finite "
                             f"bound, got shape {r.shape} and bound {reduced.bound!r}")
    cap = n if capacity is None else min(int(capacity), n)
    order = None
    seq0: list[int] = []  # the heuristic tour (none with a given bound)
    if upper_bound is None:
        tour, seq0 = heuristic_tour(d, n, capacity=capacity, seed=seed, long=reduced is not None)
        if seq0:
            order = [v - 1 for v in seq0 if 1 <= v <= n]
    if table_users is None:
        table_users = default_table_users(n, capacity, reduced is not None)
    # with reduced costs: the matrix's tables, twice as many, and the reduced costs' arc sums (module docstring)
    costs = [d] if reduced is None else [d, np.asarray(reduced.reduced, np.float64)]
    base = [0.0] if reduced is None else [0.0, float(reduced.bound)]
    many = _MAX_TABLES_REDUCED if reduced is not None and not seats_bind(capacity, n) else None
    bsets: tuple[tuple[Any, ...], ...] = (_bound_set(d, n, table_users, order, capacity, many),)
    if reduced is not None:  # the reduced costs' arc sums only
        bsets += (_bound_set(costs[1], n, 0, None, capacity),)
    roots = [b + _root_bound(c, n, bs[0], bs[2], bs[4], bs[5], bs[7], bs[8], bs[9]) for c, b, bs in zip(costs, base, bsets)]
    root = max(roots)
    if upper_bound is not None:
        ubs, source = [float(upper_bound)], "given"
    else:
        ubs, source = [tour], "tour"
        if root > 0 and seq0 and capacity != 1 and all(seq0[1 + 2 * u] == seq0[2 + 2 * u] - n for u in range(n)) \
                and n > 1:  # (at one seat every tour has that form, and the search's is good)
            # the one-seat fallback (a capacity instance): usually far above the optimum, so first
            # try bounds rising from the root bound
            ubs = [root * (1 + f) for f in (0.02, 0.05, 0.1, 0.2, 0.4) if root * (1 + f) < tour] + [tour]
            source = "rising"
    if max_root_gap is not None and source == "tour" and math.isfinite(tour) and tour > 0 \
            and (tour - root) / tour > max_root_gap:
        raise BoundsTooWeak(f"the bounded DP's root bound {root:.9g} lies {100 * (tour - root) / tour:.1f} % below "
                            f"the heuristic tour {tour:.9g}, over the {100 * max_root_gap:g} % it tries",
                            upper_bound=tour, root_bound=root, tour=seq0 or None)
    budget = np.inf if max_generated is None else int(max_generated)
    # the tables of the set with the higher root bound first: it tends to prune more, so the other's are read less
    set_order = np.argsort(-np.array(roots), kind="stable").astype(np.int64)
    tpos = bsets[0][5]
    stats = BoundedStats(tables=sum(int(bs[4].shape[0]) for bs in bsets), root_bound=root, ub_source=source,
                         table_users=int(tpos.shape[0] and (tpos[0] >= 0).sum()))
    if reduced is not None:
        stats.update(reduced_bound=reduced.bound, root_bound_matrix=roots[0], root_bound_reduced=roots[1])
    # with reduced costs, below the tour first: thresholds rising from the root (_next_fraction)
    below = reduced is not None and source == "tour" and math.isfinite(tour) and root < tour
    if below:
        ubs = [root + _FIRST_FRACTION * (tour - root)]
    generated = labels = rounds = 0
    certified = root  # the highest bound proven so far: no sequence costs less
    history: list[tuple[float, int, float]] = []  # per round below the tour: (fraction, labels generated, seconds)
    k = 0
    while k < len(ubs):
        ub = ubs[k]
        k += 1
        rounds += 1
        t_round = time.perf_counter()
        done, best, best_i, total, gen, all_m, all_pred, start = _kernel(
            n, cap, ub, np.stack(costs), np.array(base), bsets, set_order, float(budget - generated), deadline)
        generated += int(gen)
        labels += int(total)
        stats.update(labels=labels, generated=generated, upper_bound=ub, rounds=rounds)
        if not done:
            what = (f"generated over {max_generated:,} labels" if generated > budget else
                    f"ran past its {time_limit:g} s ({generated:,} labels)")
            proved = f", no sequence under {certified:.9g}" if certified > root else ""
            raise LabelBudgetExceeded(f"the bounded DP {what} (upper bound {ub:.9g}, root bound {root:.9g}{proved})",
                                      upper_bound=ub, root_bound=root, tour=seq0 or None, bound=certified)
        if best_i >= 0 and np.isfinite(best):
            break
        if ub < ubs[-1] or below:  # a round below the last: every sequence costs more than its threshold
            certified = max(certified, ub)
            stats["bound"] = certified
        if below and ub < tour:
            history.append(((ub - root) / (tour - root), int(gen), time.perf_counter() - t_round))
            left = deadline - time.perf_counter()
            f = _next_fraction(history, budget - generated, left)
            ubs.append(tour if f >= 1.0 else root + f * (tour - root))
            stats["thresholds"] = [[root + h[0] * (tour - root), h[1], h[2]] for h in history]
    else:
        if source == "given" and np.isfinite(ubs[-1]):
            raise ValueError(f"no sequence of cost <= {ubs[-1]:.9g}: the upper bound is below the optimum "
                             "or no sequence has finite cost")
        raise ValueError("no sequence has finite cost (some spots are unreachable from others)")
    # walk back: the label of layer k points into layer k-1; its last user and status give the spot
    seq = [2 * n + 1]
    seen = [0] * n  # events of each user met walking back (1: the drop-off, then the pick-up)
    i = int(best_i)
    for k in range(2 * n, 0, -1):
        m = int(all_m[start[k] + i])
        seen[m] += 1
        seq.append(1 + n + m if seen[m] == 1 else 1 + m)
        i = int(all_pred[start[k] + i])
    seq.append(0)
    seq.reverse()
    return sequence_cost(d, seq), seq, stats
