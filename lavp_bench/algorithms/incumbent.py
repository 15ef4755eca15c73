"""Tours for the TSPPD branch-and-cut: construction, local search and an LP-guided rounding.

Everything works on a sequence ``seq`` (int64 array ``0, ..., 2N+1``, the spot convention) and a
dense cost matrix in which unusable (``inf``) arcs have been replaced by a large finite penalty
(:func:`penalised`), so the arithmetic of move deltas stays finite; callers recompute the exact
cost of a result on the original matrix.

Moves (all keep every pick-up before its drop-off):

- pair relocation: take ``P_i`` and ``D_i`` out and put them back at their best two positions,
  found in ``O(L)`` with a suffix minimum over the drop-off's insertion costs;
- or-opt: move a segment of 1-3 spots forward or backward without reversing it, within the
  window the precedences allow;
- 2-opt: reverse a segment that holds no complete pair (costs may be asymmetric, so both
  directions of the segment are priced from prefix sums).

:func:`improve` runs them to a local optimum; :func:`iterated_local_search` perturbs by taking a
few random pairs out and reinserting them greedily, deterministically for a given seed.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["penalised", "insertion_tour", "improve", "iterated_local_search", "lp_guided_tour"]


def penalised(dist: np.ndarray) -> np.ndarray:
    """``dist`` as float64 with ``inf`` replaced by a penalty larger than any finite tour (and no
    larger: :func:`_move_eps` scales with the largest entry, so a huge penalty would stall the search)."""
    d = np.array(dist, dtype=np.float64)
    finite = np.isfinite(d)
    big = float(np.abs(d[finite]).max()) if finite.any() else 1.0
    d[~finite] = 2.0 * max(big, 1.0) * d.shape[0] + 1.0
    return d


@njit(cache=True)
def _best_pair_insertion(d, seq, length, p, q):
    """Cheapest way to insert pick-up ``p`` and drop-off ``q`` into ``seq[:length]``:
    ``(delta, a, b)`` meaning ``p`` after position ``a`` and ``q`` after position ``b >= a``
    (``b == a``: ``q`` right after ``p``)."""
    best = np.inf
    ba = -1
    bb = -1
    # suffix minimum of the drop-off's insertion cost after position b
    suf = np.empty(length)
    arg = np.empty(length, np.int64)
    suf[length - 1] = np.inf
    arg[length - 1] = -1
    for b in range(length - 2, -1, -1):
        c = d[seq[b], q] + d[q, seq[b + 1]] - d[seq[b], seq[b + 1]]
        if c < suf[b + 1]:
            suf[b] = c
            arg[b] = b
        else:
            suf[b] = suf[b + 1]
            arg[b] = arg[b + 1]
    for a in range(length - 1):
        u, w = seq[a], seq[a + 1]
        together = d[u, p] + d[p, q] + d[q, w] - d[u, w]
        if together < best:
            best, ba, bb = together, a, a
        if a + 1 < length - 1:
            apart = d[u, p] + d[p, w] - d[u, w] + suf[a + 1]
            if apart < best:
                best, ba, bb = apart, a, arg[a + 1]
    return best, ba, bb


@njit(cache=True)
def insert_at(seq, length, p, q, a, b, out):
    """``seq[:length]`` with ``p`` after position ``a`` and ``q`` after ``b`` written to ``out``;
    returns the new length."""
    k = 0
    for t in range(length):
        out[k] = seq[t]
        k += 1
        if t == a:
            out[k] = p
            k += 1
            if b == a:
                out[k] = q
                k += 1
        elif t == b:
            out[k] = q
            k += 1
    return length + 2


@njit(cache=True)
def _insert_pair(seq, length, p, q, a, b):
    """Inserts ``p`` after position ``a`` and ``q`` after position ``b`` of ``seq[:length]``."""
    out = np.empty(length + 2, np.int64)
    insert_at(seq, length, p, q, a, b, out)
    return out


@njit(cache=True)
def _tour_cost(d, seq):
    c = 0.0
    for t in range(seq.shape[0] - 1):
        c += d[seq[t], seq[t + 1]]
    return c


@njit(cache=True)
def insertion_tour(d, n, pairs):
    """Inserts the pairs in the order ``pairs`` (1-based ids), each at its cheapest positions."""
    seq = np.array([0, 2 * n + 1], np.int64)
    for i in pairs:
        _, a, b = _best_pair_insertion(d, seq, seq.shape[0], i, n + i)
        seq = _insert_pair(seq, seq.shape[0], i, n + i, a, b)
    return seq


@njit(cache=True)
def _remove_pair(seq, p, q):
    out = np.empty(seq.shape[0] - 2, np.int64)
    k = 0
    for t in range(seq.shape[0]):
        if seq[t] != p and seq[t] != q:
            out[k] = seq[t]
            k += 1
    return out


@njit(cache=True)
def _pair_relocate(d, n, seq, eps):
    improved = False
    for i in range(1, n + 1):
        before = _tour_cost(d, seq)
        rest = _remove_pair(seq, i, n + i)
        delta, a, b = _best_pair_insertion(d, rest, rest.shape[0], i, n + i)
        if _tour_cost(d, rest) + delta < before - eps:
            seq = _insert_pair(rest, rest.shape[0], i, n + i, a, b)
            improved = True
    return seq, improved


@njit(cache=True)
def _or_opt(d, n, seq, eps):
    """First-improvement or-opt pass over segments of length 1-3."""
    L = seq.shape[0]
    pos = np.empty(L, np.int64)
    for t in range(L):
        pos[seq[t]] = t
    for k in range(1, 4):
        for i in range(1, L - k):
            j_end = i + k - 1  # segment seq[i..j_end], never the start or the end spot
            lo, hi = 0, L - 2  # the segment may go after position j for lo <= j <= hi
            for t in range(i, j_end + 1):
                s = seq[t]
                if 1 <= s <= n:
                    if pos[s + n] > j_end:
                        hi = min(hi, pos[s + n] - 1)
                elif n < s <= 2 * n:
                    if pos[s - n] < i:
                        lo = max(lo, pos[s - n])
            a, b = seq[i - 1], seq[j_end + 1]
            first, last = seq[i], seq[j_end]
            removal = d[a, first] + d[last, b] - d[a, b]
            best = eps
            bj = -1
            for j in range(lo, hi + 1):
                if i - 1 <= j <= j_end:
                    continue
                u, w = seq[j], seq[j + 1]
                gain = removal - (d[u, first] + d[last, w] - d[u, w])
                if gain > best:
                    best, bj = gain, j
            if bj >= 0:
                out = np.empty(L, np.int64)
                c = 0
                for t in range(L):
                    if i <= t <= j_end:
                        continue
                    out[c] = seq[t]
                    c += 1
                    if t == bj:
                        for r in range(i, j_end + 1):
                            out[c] = seq[r]
                            c += 1
                return out, True
    return seq, False


@njit(cache=True)
def _two_opt(d, n, seq, eps):
    """First-improvement 2-opt pass: reverse ``seq[i..j]`` when it holds no complete pair."""
    L = seq.shape[0]
    pos = np.empty(L, np.int64)
    for t in range(L):
        pos[seq[t]] = t
    fwd = np.zeros(L)
    bwd = np.zeros(L)
    for t in range(L - 1):
        fwd[t + 1] = fwd[t] + d[seq[t], seq[t + 1]]
        bwd[t + 1] = bwd[t] + d[seq[t + 1], seq[t]]
    for i in range(1, L - 2):
        for j in range(i + 1, L - 1):
            s = seq[j]
            if n < s <= 2 * n and pos[s - n] >= i:
                break  # the pair (s - n, s) lies inside: so it does for every longer segment
            delta = (d[seq[i - 1], seq[j]] + d[seq[i], seq[j + 1]] - d[seq[i - 1], seq[i]]
                     - d[seq[j], seq[j + 1]] + (bwd[j] - bwd[i]) - (fwd[j] - fwd[i]))
            if delta < -eps:
                out = seq.copy()
                out[i:j + 1] = seq[i:j + 1][::-1]
                return out, True
    return seq, False


@njit(cache=True)
def _move_eps(d):
    """Smallest gain a move must bring: far above the rounding of its delta, so that moves
    between tours of equal cost cannot cycle (penalties make entries large)."""
    return 1e-9 * max(1.0, np.abs(d).max())


@njit(cache=True)
def improve(d, n, seq):
    """Local optimum of ``seq`` under pair relocation, or-opt and 2-opt."""
    eps = _move_eps(d)
    while True:
        seq, a = _pair_relocate(d, n, seq, eps)
        seq, b = _or_opt(d, n, seq, eps)
        if b:
            continue
        seq, c = _two_opt(d, n, seq, eps)
        if not (a or b or c):
            return seq


@njit(cache=True)
def iterated_local_search(d, n, seq, iterations, seed):
    """Improves ``seq`` by ``iterations`` rounds of (remove a few random pairs, reinsert them
    cheapest-first, local search); keeps the best tour. Deterministic for a given seed."""
    np.random.seed(seed)
    eps = _move_eps(d)
    best = improve(d, n, seq)
    best_cost = _tour_cost(d, best)
    cur, cur_cost = best, best_cost
    if n < 2:
        return best
    k_max = max(2, min(n // 4, 10))
    for _ in range(iterations):
        k = 2 + np.random.randint(k_max - 1)
        chosen = np.random.permutation(n)[:k] + 1
        s = cur
        for i in chosen:
            s = _remove_pair(s, i, n + i)
        for i in chosen:
            _, a, b = _best_pair_insertion(d, s, s.shape[0], i, n + i)
            s = _insert_pair(s, s.shape[0], i, n + i, a, b)
        s = improve(d, n, s)
        c = _tour_cost(d, s)
        if c < cur_cost - eps or (c < cur_cost * 1.002 and np.random.random() < 0.1):
            cur, cur_cost = s, c
        if c < best_cost - eps:
            best, best_cost = s, c
        elif np.random.random() < 0.02:
            cur, cur_cost = best, best_cost
    return best


@njit(cache=True)
def lp_guided_tour(d, n, xmat):
    """A tour that follows the LP: from each spot, go to the allowed unvisited spot with the
    largest LP value (ties and zeros by cost), then local search."""
    nv = 2 * n + 2
    end = nv - 1
    seq = np.empty(nv, np.int64)
    seen = np.zeros(nv, np.bool_)
    seq[0] = 0
    seen[0] = True
    u = 0
    for k in range(1, nv - 1):
        bv = -1
        bx = -1.0
        bc = np.inf
        for v in range(1, end):
            if seen[v] or (v > n and not seen[v - n]):
                continue
            if xmat[u, v] > bx + 1e-9 or (abs(xmat[u, v] - bx) <= 1e-9 and d[u, v] < bc):
                bv, bx, bc = v, xmat[u, v], d[u, v]
        seq[k] = bv
        seen[bv] = True
        u = bv
    seq[nv - 1] = end
    return improve(d, n, seq)
