"""Importer for the literature's PDTSP benchmark sets (Dumitrescu et al. 2010, RBO00, PDP-X) with
their best-known solutions, as collected by Pacheco et al. 2023 (``../shared/data/pdtsp-literature``).

The text format (``.txt``, ``.pdt``, ``.PDT``): the first line holds the number of locations ``n``
(the depot plus two per request); then one line per location, ``index x y`` for the depot (the
first) and ``index x y type pair`` for the others (``type`` 0 = pick-up, 1 = delivery; ``pair`` =
the 1-based *line position* of its partner). The index column is not reliable (71 RBO00 files
number a line ``1`` again), so a location is its line position, which is what ``pair`` refers to.
Some files end with ``-999``. Distances are Euclidean rounded to the nearest integer,
``int(d + 0.5)``; the tour is closed (it returns to the depot).

The instance (classic semantics by default: each node once along direct arcs, the literature's
objective) has one node per spot in the suite's spot order: ``0`` the depot as IS, ``1..N`` the
pick-ups (in file order), ``N+1..2N`` their deliveries, ``2N+1`` the depot again as CP (a copy:
classic semantics needs every spot on its own node). ``meta.locations`` maps each node back to
its 0-based file position.

A ``.sol`` beside the file (JSON ``{"instance", "cost", "route"}``: the closed tour as 0-based
location positions, the depot first and last) becomes the instance's ``best_known`` solution,
after its tour has been replayed by the route check and found to cost exactly ``cost``
(:func:`lavp_bench.model.route.check_best_known`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from lavp_bench.model.errors import InstanceError
from lavp_bench.model.instance import FORMAT, SEMANTICS, BestKnown, Instance, parse_instance
from lavp_bench.model.reading import read_text
from lavp_bench.model.route import check_best_known
from lavp_bench.sets.tsplib import MAX_DIMENSION
from lavp_bench.sets.tsppd import ImportResult, expand_files, import_files

__all__ = ["read_pdtsp", "import_pdtsp", "literature_set", "SETS", "read_pdtsp_solution", "with_best_known", "pdtsp_files", "is_pdtsp_file",
           "ATTRIBUTION", "SUFFIXES"]

ATTRIBUTION = ("PDTSP benchmark sets (Dumitrescu et al. 2010; Renaud, Boctor & Ouenniche 2000; PDP-X, Pacheco et "
               "al. 2023) and best-known solutions as collected by Pacheco, Martinelli, Subramanian, Toffolo & Vidal, "
               "Transportation Science 57(2), 2023 (MIT licence)")
SUFFIXES = (".txt", ".pdt")
TERMINATOR = "-999"
#: The sets, named as their folders are (``meta.set`` of an imported instance, :func:`literature_set`).
SETS = ("Dumitrescu", "RBO00", "PDP-X")
MAX_COORD = 1e9  # nint distances of such points still sum exactly in float64


def is_pdtsp_file(path: str | Path) -> bool:
    """True for the PDTSP text format's suffixes (``.txt``, ``.pdt`` in any case)."""
    return Path(path).suffix.lower() in SUFFIXES


def read_pdtsp(path: str | Path, *, semantics: str = "classic", solution: str | Path | None | bool = True) -> Instance:
    """Read one PDTSP text file as a cost-matrix :class:`~lavp_bench.model.instance.Instance`.

    ``solution``: ``True`` (default) takes the ``.sol`` beside the file if there is one, a path
    takes that file, ``False``/``None`` reads none. A solution whose tour fails the route check or
    does not cost its stated ``cost`` is refused. Raises :class:`InstanceError` naming the file,
    the line (or JSON field) and the reason.
    """
    if semantics not in SEMANTICS:
        raise ValueError(f"semantics must be one of {SEMANTICS}, got {semantics!r}")
    path = Path(path)
    coords, pair, is_pickup = _parse_text(path)
    pickups = [k for k in range(1, len(coords)) if is_pickup[k]]
    n = len(pickups)
    # locations[node] = file position (0-based) of that node, in the suite's spot order
    locations = [0, *pickups, *(pair[k] for k in pickups), 0]
    xy = np.array([coords[k] for k in locations], dtype=np.float64)
    costs = np.floor(np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1]) + 0.5)
    np.fill_diagonal(costs, 0.0)
    costs[0, -1] = costs[-1, 0] = 0.0  # both are the depot
    doc: dict[str, Any] = {
        "format": FORMAT, "name": path.stem, "costs": costs.tolist(), "semantics": semantics, "start": 0,
        "car_park": 2 * n + 1, "users": [{"pickup": 1 + i, "dropoff": 1 + n + i} for i in range(n)],
        "meta": {"source": path.name, "set": _set_of(path), "attribution": ATTRIBUTION, "end": "closed", "edge_weights": "NINT_EUC_2D",
                 "locations": locations, "coords": xy.tolist()},
    }
    inst = parse_instance(doc, source=str(path))
    sol = path.with_suffix(".sol") if solution is True else solution
    if sol and (solution is not True or Path(sol).is_file()):
        cost, tour = read_pdtsp_solution(sol, locations, instance=path)
        inst = with_best_known(inst, cost, tour, source=Path(sol).name, checked_as=str(sol))
    return inst


def _set_of(path: Path) -> str | None:
    """The set a file belongs to: the nearest enclosing folder named like one of :data:`SETS`."""
    return next((p.name for p in path.resolve().parents if p.name in SETS), None)


def literature_set(inst: Instance) -> str:
    """The literature set of an imported instance: ``meta.set``, else guessed from its name
    (``probNN*`` Dumitrescu, ``X-n*`` PDP-X, other RBO00 names), else ``"other"``."""
    known = inst.meta.get("set")
    if isinstance(known, str) and known:
        return known
    name = inst.name
    if name.startswith("prob"):
        return "Dumitrescu"
    if name.startswith("X-n"):
        return "PDP-X"
    return "RBO00" if inst.meta.get("edge_weights") == "NINT_EUC_2D" else "other"


def with_best_known(inst: Instance, cost: float, tour: list[Any], *, source: str,
                    checked_as: str | None = None) -> Instance:
    """``inst`` with the best-known solution ``(cost, tour)`` from ``source``, after the route check
    replayed ``tour`` to ``cost``; errors name ``checked_as`` (the solution file), else the instance's."""
    out = replace(inst, best_known=BestKnown(float(cost), tuple(tour), source))
    check_best_known(out, source=checked_as)  # the replay refuses nodes off the matrix too
    return out


def _parse_text(path: Path) -> tuple[list[tuple[float, float]], list[int], list[bool]]:
    """Coordinates, partner position and pick-up flag per 0-based location position."""
    src = str(path)

    def fail(line: int, reason: str) -> InstanceError:
        return InstanceError(f"line {line}: {reason}", source=src)

    lines = read_text(path, what="PDTSP file").splitlines()
    body = [(no, ln.split()) for no, ln in enumerate(lines, 1) if ln.strip()]
    if not body:
        raise InstanceError("empty file (expected the number of locations on the first line)", source=src)
    no, first = body[0]
    if len(first) != 1 or not first[0].isdigit():
        raise fail(no, f"expected the number of locations, got {' '.join(first)[:60]!r}")
    n = int(first[0])
    if n < 3 or n % 2 == 0 or n > MAX_DIMENSION:
        raise fail(no, f"the number of locations must be odd (the depot plus two per request), 3..{MAX_DIMENSION}, "
                       f"got {n}")
    rows = body[1:1 + n]
    rest = body[1 + n:]
    # a terminator may share the last location's line in some writers; it never does in these sets
    if len(rows) < n or any(toks == [TERMINATOR] for _, toks in rows):
        got = next((k for k, (_, toks) in enumerate(rows) if toks == [TERMINATOR]), len(rows))
        raise fail(rows[got][0] if got < len(rows) else (body[-1][0]),
                   f"expected {n} location lines after the count, found {got}")
    for no, toks in rest:
        if toks != [TERMINATOR]:
            raise fail(no, f"unexpected content after the {n} locations (only a '{TERMINATOR}' terminator may "
                           f"follow): {' '.join(toks)[:60]!r}")
        break
    if len(rest) > 1:
        raise fail(rest[1][0], f"unexpected content after the '{TERMINATOR}' terminator")
    coords: list[tuple[float, float]] = []
    pair = [0] * n
    kind = [-1] * n
    for pos, (no, toks) in enumerate(rows):
        want = 3 if pos == 0 else 5
        if len(toks) != want:
            what = "'index x y' (the depot)" if pos == 0 else "'index x y type pair'"
            raise fail(no, f"expected {what}, got {len(toks)} fields")
        try:
            x, y = float(toks[1]), float(toks[2])
        except ValueError:
            raise fail(no, f"coordinates must be numbers, got {toks[1][:20]!r} {toks[2][:20]!r}") from None
        if not (math.isfinite(x) and math.isfinite(y) and abs(x) <= MAX_COORD and abs(y) <= MAX_COORD):
            raise fail(no, f"coordinates must be finite numbers of magnitude at most {MAX_COORD:g}")
        coords.append((x, y))
        if pos == 0:
            continue
        if toks[3] not in ("0", "1"):
            raise fail(no, f"type must be 0 (pick-up) or 1 (delivery), got {toks[3][:20]!r}")
        if not toks[4].isdigit() or not 2 <= int(toks[4]) <= n or int(toks[4]) == pos + 1:
            raise fail(no, f"pair must be the line position 2..{n} of another location, got {toks[4][:20]!r}")
        kind[pos], pair[pos] = int(toks[3]), int(toks[4]) - 1
    for pos in range(1, n):
        q = pair[pos]
        if pair[q] != pos or kind[q] == kind[pos]:
            raise fail(rows[pos][0], f"location {pos + 1} ({'delivery' if kind[pos] else 'pick-up'}) names {q + 1} "
                                     f"as its partner, but location {q + 1} is a {'delivery' if kind[q] else 'pick-up'} "
                                     f"whose partner is {pair[q] + 1}")
    return coords, pair, [k == 0 for k in kind]


def read_pdtsp_solution(path: str | Path, locations: list[int], *,
                        instance: Path | None = None) -> tuple[float, list[int]]:
    """``(cost, walk)`` from a ``.sol`` file: the route (0-based file positions, the depot first and
    last) as a walk over the instance's nodes (``locations[node]`` = a node's file position). With
    ``instance`` (the instance file), the solution's ``instance`` key, if any, must name it (its
    name with or without the suffix: one PDP-X file writes it with)."""
    path = Path(path)
    src = str(path)
    try:
        data = json.loads(read_text(path, what="solution file"))
    except json.JSONDecodeError as e:
        raise InstanceError(f"malformed JSON at line {e.lineno} column {e.colno}: {e.msg}", source=src) from None
    except (ValueError, RecursionError) as e:
        raise InstanceError(f"malformed JSON: {str(e)[:80]}", source=src) from None
    if not isinstance(data, dict):
        raise InstanceError(f"expected a JSON object, got {type(data).__name__}", source=src)
    cost, route = data.get("cost"), data.get("route")
    named = data.get("instance")
    if instance is not None and named is not None and named not in (instance.stem, instance.name):
        raise InstanceError(f"names instance {str(named)[:60]!r}, not {instance.stem!r}", source=src, field="instance")
    if isinstance(cost, bool) or not isinstance(cost, (int, float)) or not math.isfinite(cost) or cost < 0:
        raise InstanceError(f"must be a non-negative number, got {str(cost)[:40]}", source=src, field="cost")
    n_loc = len(locations) - 1
    if not isinstance(route, list) or len(route) < 2:
        raise InstanceError("must be a list of 0-based location positions, the depot 0 first and last", source=src,
                            field="route")
    for i, v in enumerate(route):
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < n_loc:
            raise InstanceError(f"must be a location position in 0..{n_loc - 1}, got {str(v)[:40]}", source=src,
                                field=f"route[{i}]")
    if route[0] != 0 or route[-1] != 0:
        raise InstanceError("the closed tour must start and end at the depot 0", source=src, field="route")
    node_of = {loc: node for node, loc in enumerate(locations[:-1])}
    return float(cost), [0, *(node_of[v] for v in route[1:-1]), len(locations) - 1]


def import_pdtsp(paths: Iterable[str | Path], out_dir: str | Path, *, semantics: str = "classic",
                 strict: bool = False) -> ImportResult:
    """Convert PDTSP files (files or folders, :func:`pdtsp_files`), each with the ``.sol`` beside it
    if any, into ``lavp-instance/1`` files ``out_dir/NAME.json``; failures as in
    :func:`lavp_bench.sets.tsppd.import_tsppd` (one error per bad file, or the first raised with ``strict``)."""
    if semantics not in SEMANTICS:
        raise ValueError(f"semantics must be one of {SEMANTICS}, got {semantics!r}")
    return import_files(pdtsp_files(paths), out_dir, lambda f: read_pdtsp(f, semantics=semantics), strict=strict)


def pdtsp_files(paths: Iterable[str | Path]) -> list[Path]:
    """Files and folders (each folder's PDTSP files, recursively, sorted) as a list of files."""
    return expand_files(paths, is_pdtsp_file, "PDTSP files (*.txt, *.pdt)", recursive=True)

