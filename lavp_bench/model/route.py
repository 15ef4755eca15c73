"""The one route check every solver's walk goes through (DESIGN section 3).

It replays a walk against DESIGN section 1 and recomputes everything the harness records: the
distance, the event order and each user's wait and ride. Solvers' own claims are never used.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from lavp_bench.model.errors import InstanceError
from lavp_bench.model.grid import SQRT2, is_legal_move
from lavp_bench.model.instance import Instance


@dataclass
class RouteCheck:
    """Result of :func:`check_route`. On failure ``violation`` says why and ``step`` where."""

    valid: bool
    distance: float | None = None
    events: list[str] = field(default_factory=list)  # e.g. ["P1", "P2", "D1", "D2"] (1-based users)
    wait: list[float] = field(default_factory=list)  # per user: distance from start to pick-up
    ride: list[float] = field(default_factory=list)  # per user: distance from pick-up to drop-off
    steps: int = 0
    violation: str | None = None
    step: int | None = None  # index into the walk of the offending cell

    @property
    def order(self) -> str:
        """The event order as one string, ``"P1 P2 D1 D2"``."""
        return " ".join(self.events)


def check_route(instance: Instance, walk: Sequence[Any]) -> RouteCheck:
    """Replay ``walk`` (cells, or node indices on cost-matrix instances) and check it.

    Rules: the walk starts at IS (t=0 counts as a visit); each step is one legal move (grid) or
    one arc (cost matrix); user n is on board the first time the walk stands on ``P_n`` and served
    the first time it stands on ``D_n`` strictly after; the walk ends as soon as all users are
    served and it stands on CP, and not before.

    On a ``classic`` cost-matrix instance the walk is exactly the node sequence: it steps only
    onto the instance's spot nodes, each once, and every step acts (a pick-up, a drop-off after
    its pick-up, or CP last), so no route passes through another node (:func:`_classic_violation`).
    """
    if walk is None or len(walk) == 0:
        return RouteCheck(False, violation="empty walk", step=0)
    cells = []
    for i, c in enumerate(walk):
        entry = _as_cell(c) if instance.is_grid else _as_integral(c)
        if entry is None:
            what = "a cell [x, y] of two integers" if instance.is_grid else "a node index"
            return RouteCheck(False, violation=f"walk entry {c!r} is not {what}", step=i)
        cells.append(entry)
    serving = ServingState(instance)
    n_straight = n_diag = 0
    extra = 0.0  # cost-matrix distance
    visited = {cells[0]}  # nodes stepped on (classic semantics)
    if cells[0] != instance.start:
        return RouteCheck(False, violation=f"walk starts at {_show(cells[0])}, not at IS {_show(instance.start)}", step=0)
    serving.visit(cells[0], 0.0)
    for i in range(1, len(cells)):
        if serving.done(cells[i - 1]):
            return RouteCheck(False, violation=f"walk goes on after the route ended (all served, on CP) at step {i - 1}",
                              step=i)
        a, b = cells[i - 1], cells[i]
        if instance.is_grid:
            if not is_legal_move(instance.blocked, a, b, instance.corner_cutting):
                return RouteCheck(False, violation=f"illegal move {_show(a)} -> {_show(b)}: {_why_illegal(instance, a, b)}",
                                  step=i)
            if a[0] != b[0] and a[1] != b[1]:
                n_diag += 1
            else:
                n_straight += 1
        else:
            if not 0 <= b < instance.costs.shape[0]:
                return RouteCheck(False, violation=f"node {b} is not in the cost matrix", step=i)
            if a == b:
                return RouteCheck(False, violation=f"standing still at node {a} is not a move", step=i)
            if instance.classic:
                why = _classic_violation(instance, serving, visited, b)
                if why:
                    return RouteCheck(False, violation=why, step=i, events=serving.events)
                visited.add(b)
            extra += float(instance.costs[a, b])
        serving.visit(b, n_straight + n_diag * SQRT2 + extra)
    if not serving.done(cells[-1]):
        missing = [f"user {u + 1} ({'not picked up' if p is None else 'not dropped off'})"
                   for u, (p, d) in enumerate(zip(serving.picked_at, serving.served_at)) if d is None]
        why = "unserved: " + ", ".join(missing) if missing else f"ends at {_show(cells[-1])}, not at CP {_show(instance.car_park)}"
        return RouteCheck(False, violation=why, step=len(cells) - 1, events=serving.events)
    distance = n_straight + n_diag * SQRT2 + extra
    return RouteCheck(
        True, distance=distance, events=serving.events, steps=len(cells) - 1,
        wait=[float(p) for p in serving.picked_at],
        ride=[float(d - p) for d, p in zip(serving.served_at, serving.picked_at)],
    )


#: Relative tolerance of a best-known cost against its tour's replayed distance (float sums).
BKS_RTOL = 1e-9


def check_best_known(instance: Instance, *, source: str | None = None) -> RouteCheck:
    """Replay the instance's best-known tour; raise :class:`InstanceError` (naming ``source``, else
    the instance's file, and the field) if it breaks a rule (precedence, each node once, ...) or its
    distance is not the stated cost. Returns the check (``None``-free) when it holds."""
    bks = instance.best_known
    if bks is None:
        raise InstanceError("no best-known solution to check", source=source or instance.source, field="best_known")
    check = check_route(instance, list(bks.tour))
    where = source or instance.source
    if not check.valid:
        raise InstanceError(f"tour fails the route check at step {check.step}: {check.violation}", source=where,
                            field="best_known.tour")
    assert check.distance is not None
    if abs(check.distance - bks.cost) > BKS_RTOL * max(1.0, bks.cost):
        raise InstanceError(f"states {bks.cost:g} but its tour measures {check.distance:g}", source=where,
                            field="best_known.cost")
    return check


def trim_to_route_end(instance: Instance, walk: Sequence[Any]) -> list[Any]:
    """The prefix of ``walk`` that stops where the route ends (all users served, standing on CP).

    Concatenated legs can pass over the last drop-off early and over CP later; the route ends
    there, and :func:`check_route` rejects any step after it.
    """
    serving = ServingState(instance)
    for t, cell in enumerate(walk):
        key = tuple(cell) if instance.is_grid else cell
        serving.visit(key, 0.0)
        if serving.done(key):
            return list(walk[:t + 1])
    return list(walk)


class ServingState:
    """Serving status along a walk (DESIGN section 1): first visit of ``P_n`` boards user n, the
    first visit of ``D_n`` after that serves them; several events may share one visit."""

    def __init__(self, instance: Instance):
        self.car_park = instance.car_park
        self.pickups: dict[Any, list[int]] = {}
        self.dropoffs: dict[Any, list[int]] = {}
        for u, user in enumerate(instance.users):
            self.pickups.setdefault(user.pickup, []).append(u)
            self.dropoffs.setdefault(user.dropoff, []).append(u)
        self.picked_at: list[float | None] = [None] * instance.n_users
        self.served_at: list[float | None] = [None] * instance.n_users
        self.left = instance.n_users
        self.events: list[str] = []

    def visit(self, cell: Any, dist: float) -> None:
        # drop-offs first: P_n != D_n, so one visit never boards and serves the same user
        for u in self.dropoffs.get(cell, ()):
            if self.picked_at[u] is not None and self.served_at[u] is None:
                self.served_at[u] = dist
                self.left -= 1
                self.events.append(f"D{u + 1}")
        for u in self.pickups.get(cell, ()):
            if self.picked_at[u] is None:
                self.picked_at[u] = dist
                self.events.append(f"P{u + 1}")

    def done(self, cell: Any) -> bool:
        return self.left == 0 and cell == self.car_park


def _classic_violation(instance: Instance, serving: ServingState, visited: set[int], node: int) -> str | None:
    """Why stepping onto ``node`` breaks classic semantics (None if it does not). Spots are distinct
    nodes there (:func:`lavp_bench.model.instance.validate`), so each node is one spot."""
    spot = instance.spots.index(node) if node in instance.spots else None
    rule = "classic semantics: each node once, along direct arcs"
    if spot is None:
        return f"passes through node {node}, which is no spot of the instance ({rule})"
    if node in visited:
        return f"visits node {node} a second time ({rule})"
    n = instance.n_users
    if n < spot <= 2 * n and serving.picked_at[spot - n - 1] is None:
        return f"passes through node {node} (D{spot - n}) before its pick-up ({rule})"
    if spot == instance.car_park_index and serving.left:
        return f"passes through the car park (node {node}) with {serving.left} user(s) not served ({rule})"
    return None


def _as_integral(v: Any) -> int | None:
    """``v`` as an int if it is an integral number (3, 3.0, numpy ints), else None."""
    if isinstance(v, bool):
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return int(f) if f.is_integer() else None


def _as_cell(c: Any) -> tuple[int, int] | None:
    try:
        if len(c) != 2:
            return None
    except TypeError:
        return None
    x, y = _as_integral(c[0]), _as_integral(c[1])
    return None if x is None or y is None else (x, y)


def _show(spot: Any) -> str:
    return str(list(spot)) if isinstance(spot, tuple) else str(spot)


def _why_illegal(instance: Instance, a, b) -> str:
    dx, dy = b[0] - a[0], b[1] - a[1]
    X, Y = instance.shape
    if (dx, dy) == (0, 0):
        return "standing still is not a move"
    if abs(dx) > 1 or abs(dy) > 1:
        return "not a neighbouring cell"
    if not (0 <= b[0] < X and 0 <= b[1] < Y):
        return "off the grid"
    if instance.blocked[b]:
        return "onto an obstacle"
    return "cuts a blocked corner (corner_cutting is false)"
