"""Regression checks of a sweep against a committed baseline (the engine of ``lavp-bench check``).

A baseline is the per-run CSV of ``lavp-bench report --csv`` (:data:`lavp_bench.harness.store.REPORT_COLUMNS`).
:func:`compare` matches current runs to baseline runs by :func:`run_identity` - instance name,
instance content hash, solver, params, seed - and judges each pair:

- a proven-optimal run of a reference solver (``exact``, ...) must reproduce its distance to
  :data:`EXACT_ATOL` (1e-9), up or down, and an instance's proven optimum must not move: either
  change means the model or the route check changed;
- a run that was ``ok`` must stay ``ok`` (not become ``invalid``, ``incomplete``, ``error``,
  ``timeout`` or ``skipped``);
- any other ``ok`` run's checked distance may rise by at most its solver's :class:`Tolerance`
  (exact by default: same code, same seed, same result; see :func:`tolerance_for`);
- runtimes are summarised as geometric-mean ratios now/baseline per solver and fail only past an
  explicit ``max_slowdown``, since machines differ.

Runs in the baseline that are missing now, or instances whose file changed (same name, another
content hash), make the comparison impossible: exit code 2. With ``strict`` every change of
output (an improvement, an order change, a failure turning into another failure, a run the
baseline lacks) fails too, which is what a project checking that nothing moved without an update
of its baseline wants.

Exit codes: 0 no regression, 1 regression, 2 cannot compare (2 wins over 1: a partial comparison is
no verdict, though its findings are still listed).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from lavp_bench.model.errors import LavpError
from lavp_bench.model.solver import Solver, get_solver_class
from lavp_bench.reports.tables import markdown_table, solver_label

#: Absolute slack of an "exact" distance comparison (floating-point sums of 1 and sqrt 2).
EXACT_ATOL = 1e-9
#: Runtime columns compared as ratios.
TIME_COLUMNS = ("prep_s", "solve_s", "wall_s")
#: Seconds added to both sides of a runtime ratio, so millisecond runs do not make noise ratios.
TIME_FLOOR_S = 0.01
#: Columns that identify a run (see :func:`run_identity`).
KEY_COLUMNS = ("instance", "instance_hash", "solver", "params", "seed")

#: Finding kinds, most serious first. ``regression`` always fails; ``changed``, ``improved`` and
#: ``new`` fail only with ``strict``; ``tolerated`` never fails; ``missing`` / ``instance`` cannot compare.
KINDS = ("instance", "missing", "regression", "changed", "improved", "new", "tolerated")

RunId = tuple[str, str, str, str, int]


@dataclass(frozen=True)
class Tolerance:
    """How far a run's checked distance may rise above its baseline value: ``max(abs, rel * d0)``.

    The default (both 0) is an exact comparison, up to :data:`EXACT_ATOL`.
    """

    rel: float = 0.0  # fraction of the baseline distance (0.02 = 2%)
    abs: float = 0.0  # distance units

    def allowed(self, baseline_distance: float) -> float:
        """The largest rise that is not a regression."""
        return max(EXACT_ATOL, self.abs, self.rel * abs(baseline_distance))

    @property
    def exact(self) -> bool:
        return self.rel == 0 and self.abs == 0

    def __str__(self) -> str:
        if math.isinf(self.rel) or math.isinf(self.abs):
            return "inf"
        if self.exact:
            return "exact"
        return "+".join(p for p in (f"{100 * self.rel:g}%" if self.rel else "", f"{self.abs:g}" if self.abs else "") if p)


EXACT = Tolerance()


def parse_tolerance(text: str) -> Tolerance:
    """``2%`` (relative to the baseline distance), ``0.5`` (distance units), ``2%+0.5`` (the larger
    of both), ``0`` / ``exact``, ``inf`` (any rise; status changes still count)."""
    t = text.strip().lower()
    if t in ("exact", "0", "0%"):
        return EXACT
    if t in ("inf", "any"):
        return Tolerance(rel=math.inf)
    rel = ab = 0.0
    try:
        for part in t.split("+"):
            part = part.strip()
            if part.endswith("%"):
                rel = float(part[:-1]) / 100.0
            else:
                ab = float(part)
    except ValueError:
        raise LavpError(f"bad tolerance {text!r}: use 2% (relative), 0.5 (distance units), 2%+0.5, exact or inf") from None
    if rel < 0 or ab < 0 or math.isnan(rel) or math.isnan(ab):
        raise LavpError(f"bad tolerance {text!r}: must not be negative")
    return Tolerance(rel=rel, abs=ab)


def parse_tolerances(items: Iterable[str]) -> dict[str, Tolerance]:
    """Parse ``--tolerance`` values: each ``SOLVER=VALUE[,SOLVER=VALUE...]``; ``*`` names every
    solver not named otherwise. Later items override earlier ones."""
    out: dict[str, Tolerance] = {}
    for item in items:
        for part in filter(None, (p.strip() for p in item.split(","))):
            name, eq, value = part.partition("=")
            if not eq or not name.strip():
                raise LavpError(f"bad --tolerance {part!r}: use SOLVER=VALUE, e.g. dlaco=2% or '*=1%'")
            out[name.strip()] = parse_tolerance(value)
    return out


def tolerance_for(solver: str, tolerances: Mapping[str, Tolerance] | None = None) -> tuple[Tolerance, str]:
    """A solver's tolerance and where it came from.

    Order: ``tolerances[solver]``, then ``tolerances["*"]``, then the solver class's declared
    ``Solver.regression_tolerance`` (for solvers whose results are known to vary across machines;
    ``exact`` unless it says otherwise), then exact for a solver this install lacks.
    """
    tolerances = tolerances or {}
    if solver in tolerances:
        return tolerances[solver], "--tolerance"
    if "*" in tolerances:
        return tolerances["*"], "--tolerance *"
    cls = _solver_class(solver)
    if cls is not None:
        own = parse_tolerance(cls.regression_tolerance)
        if not own.exact:
            return own, "solver default"
    return EXACT, "default"


def _solver_class(name: str) -> type[Solver] | None:
    try:
        return get_solver_class(name)
    except Exception:  # a baseline may name a solver this install lacks; its runs then show as missing
        return None


def run_identity(row: Mapping[str, Any]) -> RunId:
    """``(instance, instance_hash, solver, params, seed)``; empty params and seeds normalised."""
    seed = row.get("seed")
    return (str(row["instance"]), str(row["instance_hash"]), str(row["solver"]), row.get("params") or "",
            int(seed) if seed not in (None, "") else 0)


def is_proven_reference(row: Mapping[str, Any]) -> bool:
    """An ``ok`` run of a reference solver whose distance is its instance's proven optimum."""
    if row.get("status") != "ok" or row.get("distance") is None:
        return False
    ref = row.get("is_reference")
    if ref is None:  # CSV rows have no is_reference column: ask the solver class
        cls = _solver_class(row["solver"])
        ref = cls.reference if cls is not None else False
    if not ref:
        return False
    if row.get("proven_optimal") is not None:
        return bool(row["proven_optimal"])
    return row.get("optimum_kind") == "proven" and row.get("optimum") is not None \
        and abs(row["distance"] - row["optimum"]) <= EXACT_ATOL


# ------------------------------------------------------------------------------------------ results


@dataclass
class Finding:
    """One thing that differs between a run (or instance) and its baseline."""

    kind: str  # one of KINDS
    what: str  # "distance", "status", "order", "optimum", "run", "instance file"
    instance: str
    solver: str = ""  # solver label (solver:params)
    seed: int | None = None
    baseline: str = ""
    now: str = ""
    change: str = ""
    note: str = ""

    def fails(self, strict: bool) -> bool:
        return self.kind == "regression" or (strict and self.kind in ("changed", "improved"))


@dataclass
class RuntimeRatio:
    """Geometric-mean ratios now/baseline of one solver's runtimes, over runs ``ok`` in both."""

    solver: str  # solver label
    runs: int
    ratios: dict[str, float | None]  # column -> ratio (None if no pair had the column)
    fails: bool = False

    @property
    def worst(self) -> float | None:
        vals = [v for v in self.ratios.values() if v is not None]
        return max(vals) if vals else None


@dataclass
class CheckResult:
    """The verdict of :func:`compare`: exit code, findings, runtime ratios, and a markdown table."""

    exit_code: int
    findings: list[Finding]
    runtime: list[RuntimeRatio]
    compared: int  # runs present in both
    baseline_runs: int
    runs: int
    strict: bool = False
    max_slowdown: float | None = None
    tolerances: dict[str, str] = field(default_factory=dict)  # solver -> "2% (--tolerance)"
    time_floor: float = TIME_FLOOR_S

    @property
    def verdict(self) -> str:
        return {0: "no regression", 1: "REGRESSION", 2: "CANNOT COMPARE"}[self.exit_code]

    def count(self, kind: str) -> int:
        return sum(f.kind == kind for f in self.findings)

    def summary(self) -> str:
        """One line: verdict, exit code and counts."""
        counts = ", ".join(f"{self.count(k)} {k}" for k in KINDS if self.count(k))
        slow = sum(r.fails for r in self.runtime)
        if slow:
            counts += (", " if counts else "") + f"{slow} solver(s) slower than {self.max_slowdown:g}x"
        return (f"lavp-bench check: {self.verdict} (exit {self.exit_code}); {self.compared} of {self.baseline_runs} "
                f"baseline runs compared ({self.runs} runs now)" + (f"; {counts}" if counts else ""))

    def markdown(self) -> str:
        """The full report: summary, what changed (most serious first), runtime ratios, tolerances."""
        parts = [f"## lavp-bench check: {self.verdict} (exit {self.exit_code})", self.summary().split("; ", 1)[-1] + "."]
        if self.findings:
            order = {k: i for i, k in enumerate(KINDS)}
            rows = [[f"**{f.kind}**" if f.fails(self.strict) or f.kind in ("missing", "instance") else f.kind,
                     f.instance, f.solver, "" if f.seed is None else f.seed, f.what, f.baseline, f.now, f.change,
                     f.note]
                    for f in sorted(self.findings, key=lambda f: (order[f.kind], f.instance, f.solver, f.seed or 0))]
            parts.append("### What changed\n\n" + markdown_table(
                ["kind", "instance", "solver", "seed", "what", "baseline", "now", "change", "note"], rows))
        else:
            parts.append("No run differs from its baseline.")
        if self.runtime:
            limit = f"fails past {self.max_slowdown:g}x" if self.max_slowdown else "informational: no --max-slowdown"
            rows = [[r.solver, r.runs, *(_fmt_ratio(r.ratios.get(c)) for c in TIME_COLUMNS),
                     "**too slow**" if r.fails else "ok"] for r in self.runtime]
            parts.append(f"### Runtime now / baseline (geometric mean over runs ok in both, {self.time_floor:g} s "
                         f"added to each side; {limit})\n\n" + markdown_table(["solver", "runs", *TIME_COLUMNS, "verdict"], rows))
        if self.tolerances:
            parts.append("Distance tolerances: " + "; ".join(f"{s} {t}" for s, t in sorted(self.tolerances.items()))
                         + ". Proven-optimal reference runs: exact to 1e-9." + (" Strict: any change fails." if self.strict else ""))
        return "\n\n".join(parts) + "\n"


# ----------------------------------------------------------------------------------------- compare


def compare(rows: Sequence[Mapping[str, Any]], baseline_rows: Sequence[Mapping[str, Any]],
            tolerances: Mapping[str, Tolerance] | None = None, *, strict: bool = False,
            max_slowdown: float | None = None, time_floor: float = TIME_FLOOR_S) -> CheckResult:
    """Compare current run rows (``ResultStore.rows()`` or a CSV) with baseline rows, run by run.

    ``tolerances`` maps solver names (or ``*``) to :class:`Tolerance` (see :func:`tolerance_for`);
    ``strict`` fails on any change of output; ``max_slowdown`` fails a solver whose geometric-mean
    runtime ratio in any of :data:`TIME_COLUMNS` exceeds it.
    """
    now, dup_now = _index(rows)
    base, dup_base = _index(baseline_rows)
    findings: list[Finding] = []
    for where, dups in (("db", dup_now), ("baseline", dup_base)):
        for k in dups:
            findings.append(Finding("instance", "run", k[0], _label(k), k[4], note=f"run listed twice in the {where}"))

    # instances whose file changed: same name, other content hash (their runs then cannot match)
    hashes_now, hashes_base = defaultdict(set), defaultdict(set)
    for k in now:
        hashes_now[k[0]].add(k[1])
    for k in base:
        hashes_base[k[0]].add(k[1])
    changed_files = set()
    for name in sorted(set(hashes_now) & set(hashes_base)):
        gone, came = hashes_base[name] - hashes_now[name], hashes_now[name] - hashes_base[name]
        if gone and came:
            changed_files.add(name)
            findings.append(Finding("instance", "instance file", name, baseline=", ".join(h[:12] for h in sorted(gone)),
                                    now=", ".join(h[:12] for h in sorted(came)),
                                    note="same name, other content hash: the instance file changed"))

    for k in base.keys() - now.keys():
        if k[0] not in changed_files:
            findings.append(Finding("missing", "run", k[0], _label(k), k[4], baseline=base[k].get("status") or "",
                                    now="absent", note="baseline run not in the db"))
    for k in now.keys() - base.keys():
        if k[0] not in changed_files:
            findings.append(Finding("new", "run", k[0], _label(k), k[4], now=now[k].get("status") or "",
                                    note="not in the baseline"))

    used_tolerances: dict[str, str] = {}
    matched = sorted(base.keys() & now.keys())
    for k in matched:
        tol, source = tolerance_for(k[2], tolerances)
        findings.extend(_compare_run(k, base[k], now[k], tol))
        if not is_proven_reference(base[k]):
            used_tolerances[k[2]] = f"{tol} ({source})"
    findings.extend(_compare_optima(base.values(), now.values()))

    runtime = _runtime_ratios([(base[k], now[k]) for k in matched], time_floor)
    for r in runtime:
        r.fails = max_slowdown is not None and r.worst is not None and r.worst > max_slowdown

    cannot = any(f.kind in ("instance", "missing") for f in findings) or (strict and any(f.kind == "new" for f in findings))
    failed = any(f.fails(strict) for f in findings) or any(r.fails for r in runtime)
    code = 2 if cannot else 1 if failed else 0
    return CheckResult(code, findings, runtime, len(matched), len(base) + len(dup_base), len(now) + len(dup_now),
                       strict, max_slowdown, used_tolerances, time_floor)


def _index(rows: Iterable[Mapping[str, Any]]) -> tuple[dict[RunId, Mapping[str, Any]], list[RunId]]:
    out: dict[RunId, Mapping[str, Any]] = {}
    dups = []
    for r in rows:
        try:
            k = run_identity(r)
        except (KeyError, TypeError, ValueError) as e:
            raise LavpError(f"a run row lacks its identity ({', '.join(KEY_COLUMNS)}): {e}") from None
        if k in out:
            dups.append(k)
        out[k] = r
    return out, dups


def _label(k: RunId) -> str:
    return solver_label({"solver": k[2], "params": k[3]})


def _compare_run(k: RunId, b: Mapping[str, Any], r: Mapping[str, Any], tol: Tolerance) -> list[Finding]:
    def finding(kind: str, what: str, baseline: str, now: str, change: str = "", note: str = "") -> Finding:
        return Finding(kind, what, k[0], _label(k), k[4], baseline, now, change, note)

    sb, sr = b.get("status"), r.get("status")
    if sb != sr:
        msg = (r.get("message") or "")[:120]
        if sb == "ok":
            return [finding("regression", "status", "ok", sr, f"ok → {sr}", msg)]
        return [finding("improved" if sr == "ok" else "changed", "status", sb, sr, f"{sb} → {sr}", msg)]
    if sb != "ok":
        return []
    kind_b, kind_r = b.get("distance_kind") or "grid", r.get("distance_kind") or "grid"
    if kind_b != kind_r:
        return [finding("regression", "distance kind", kind_b, kind_r, f"{kind_b} → {kind_r}", "distances not comparable")]
    d0, d = b.get("distance"), r.get("distance")
    if d0 is None or d is None:
        return [finding("regression", "distance", _fmt(d0), _fmt(d), note="an ok run without a checked distance")]
    out = []
    diff = d - d0
    gap = _gap_change(b, r)
    proven = is_proven_reference(b)
    if proven:
        if abs(diff) > EXACT_ATOL:
            out.append(finding("regression", "distance", _fmt(d0), _fmt(d), _fmt_change(d0, d),
                               "reference run at the proven optimum changed: the model or the route check changed"))
    elif diff > tol.allowed(d0):
        out.append(finding("regression", "distance", _fmt(d0), _fmt(d), _fmt_change(d0, d) + gap, f"tolerance {tol}"))
    elif diff < -tol.allowed(d0):
        out.append(finding("improved", "distance", _fmt(d0), _fmt(d), _fmt_change(d0, d) + gap, f"tolerance {tol}"))
    elif abs(diff) > EXACT_ATOL:
        out.append(finding("tolerated", "distance", _fmt(d0), _fmt(d), _fmt_change(d0, d) + gap, f"tolerance {tol}"))
    if not out and (proven or tol.exact) and (b.get("order") or "") != (r.get("order") or ""):
        out.append(finding("changed", "order", b.get("order") or "", r.get("order") or "",
                           note="same distance, other event order"))
    return out


def _compare_optima(base: Iterable[Mapping[str, Any]], now: Iterable[Mapping[str, Any]]) -> list[Finding]:
    """An instance's proven optimum must not move (whichever reference run proves it)."""

    def optima(rows):
        out = {}
        for r in rows:
            out[(r["instance"], r["instance_hash"], r.get("distance_kind") or "grid")] = (r.get("optimum_kind"), r.get("optimum"))
        return out

    ob, on = optima(base), optima(now)
    findings = []
    for key, (kind_b, opt_b) in sorted(ob.items()):
        if kind_b != "proven" or key not in on:  # an instance absent now is reported as missing runs
            continue
        kind_n, opt_n = on[key]
        if kind_n != "proven" or opt_n is None or abs(opt_n - opt_b) > EXACT_ATOL:
            findings.append(Finding("regression", "optimum", key[0], baseline=f"{_fmt(opt_b)} (proven)",
                                    now=f"{_fmt(opt_n)} ({kind_n})" if kind_n else "none",
                                    change=_fmt_change(opt_b, opt_n) if opt_n is not None else "",
                                    note=f"{key[2]} proven optimum moved"))
    return findings


def _runtime_ratios(pairs: list[tuple[Mapping[str, Any], Mapping[str, Any]]], floor: float) -> list[RuntimeRatio]:
    logs: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    counts: dict[str, int] = defaultdict(int)
    for b, r in pairs:
        if b.get("status") != "ok" or r.get("status") != "ok":
            continue
        label = solver_label(r)
        counts[label] += 1
        for c in TIME_COLUMNS:
            t0, t = b.get(c), r.get(c)
            if t0 is not None and t is not None:
                logs[label][c].append(math.log((t + floor) / (t0 + floor)))
    return [RuntimeRatio(label, counts[label], {c: math.exp(sum(v) / len(v)) if (v := logs[label].get(c)) else None
                                                for c in TIME_COLUMNS}) for label in sorted(counts)]


def _gap_change(b: Mapping[str, Any], r: Mapping[str, Any]) -> str:
    g0, g = b.get("gap_pct"), r.get("gap_pct")
    return f"; gap {g0:.2f}% → {g:.2f}%" if g0 is not None and g is not None else ""


def _fmt(v: float | None) -> str:
    return "" if v is None else f"{v:.6f}"


def _fmt_change(d0: float, d: float) -> str:
    diff = d - d0
    if abs(diff) < 1e-3:
        return f"{diff:+.2e}"
    return f"{diff:+.4f}" + (f" ({100 * diff / d0:+.2f}%)" if d0 else "")


def _fmt_ratio(v: float | None) -> str:
    return "" if v is None else f"{v:.2f}x"
