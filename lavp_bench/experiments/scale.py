"""``lavp-bench bench scale``: how cost grows with users and map size.

Every benchmark (this one, :mod:`.tsppd`, :mod:`.city`) is a plan of (solver spec, instances) pairs run through
:func:`lavp_bench.harness.run_sweep` into one SQLite db (``OUT/<name>.db`` unless told otherwise),
so a rerun of the same command resumes and only runs what is missing. Tables (markdown + CSV) and
log-log plots are then built from the stored rows, never the other way round. Gaps are the
store's: against a proven optimum where a reference solver proved one (the exact DP, CP-SAT on
integral costs, the visibility graph for continuous routes), else against the best value any
reference solver found (``best-known``).

``bench scale`` has two sweeps on the shipped Moving AI street maps (``instances/city/maps``),
``corner_cutting: false`` (the maps' own convention):

- **users**: the whole 256x256 ``map_path`` (default ``Berlin_1_256.map``), ``N`` from ``users``
  plus the DP points ``dp_users`` (``count`` instances each, seeded per ``N`` so an instance does
  not depend on the other ``N`` asked for). Exact (DP; skipped above ``dp_max_users`` with its
  reason), OR-Tools routing at each of ``ortools_limits`` and CP-SAT, OR-Tools routing at
  ``reference_limit`` where the DP does not reach (the reference there: best-known), DL-ACO with
  its big-map options (:data:`DLACO_BIG_MAP`: the paper defaults leave long pairs unconnected on
  256x256 maps), DL-ACO's sequencing layer alone (:data:`DLACO_SEQUENCING`), and up to
  ``dlaco_default_max_users`` the paper-default DL-ACO and :data:`DLACO_OCTILE_BIG_MAP` (to show
  where the ants alone fail).
- **sizes**: centred ``S x S`` crops of ``size_map_path`` (default ``Paris_1_256.map``, whose
  built-up centre makes OMPL plan), ``S`` in ``sizes`` (the crops are nested: the map grows around
  the same centre), ``size_users`` users. Exact, OR-Tools, the four DL-ACO variants, the
  visibility graph (continuous optimum), OMPL on ``ompl_sizes`` only (it plans every spot pair
  without a straight line, its time per pair each) and the random walk on ``random_sizes`` only
  (best of 500 random walks is hopeless beyond the paper's 20x20).

DP memory is measured apart from the sweep: for each ``N >= dp_probe_min_users`` the DP runs
once more in a fresh process under :mod:`tracemalloc` (numpy reports its buffers to it) and
``ru_maxrss``, next to the :func:`lavp_bench.algorithms.sequencing.dp_memory_bytes` estimate
(``OUT/dp_memory.json``, resumable too).
DQN is not part of these benchmarks: it trains per instance (the paper: ~28 min for 3500
episodes on 20x20), which no growth curve over dozens of instances can afford.

Timings are wall-clock seconds on whatever machine runs the bench; shared machines make them
noisy, so the tables also give growth exponents and ratios, and record the load average.
"""

from __future__ import annotations

import json
import statistics
import time
from collections import defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lavp_bench.algorithms.sequencing import DEFAULT_MAX_USERS, dp_memory_bytes
from lavp_bench.experiments import driver
from lavp_bench.experiments.presets import (
    DLACO_BIG_MAP,
    DLACO_OCTILE_BIG_MAP,
    DLACO_SEQUENCING,
    FAMILIES,
    GAP_EPS,
    RUNS_CSV_COLUMNS,
    exact_spec,
)
from lavp_bench.harness.plans import PlanEntry
from lavp_bench.harness.record import Rows
from lavp_bench.model.errors import LavpError
from lavp_bench.model.instance import Instance, read_movingai
from lavp_bench.model.outputs import atomic_output, write_text
from lavp_bench.model.solver import parse_spec
from lavp_bench.reports.frame import first_message, grouped_table, mean_series, status_note
from lavp_bench.reports.headers import bench_header
from lavp_bench.reports.plots import line_plot, pyplot
from lavp_bench.reports.stats import fmt_bytes, fmt_s, growth_exponent, mean, per_step_factor, solver_time
from lavp_bench.reports.tables import markdown_table, row_label, write_csv, write_table_csv
from lavp_bench.sets.generate import crop_center, draw_set
from lavp_bench.sets.shipped import DEFAULT_MAP, DEFAULT_SIZE_MAP


@dataclass(frozen=True)
class ScaleConfig:
    """What ``bench scale`` runs (see the module docstring); :data:`SCALE_FULL` and
    :data:`SCALE_QUICK` are the two presets, ``dataclasses.replace`` makes variants."""

    users: tuple[int, ...] = (1, 2, 5, 10, 20, 50)
    dp_users: tuple[int, ...] = (8, 10, 12, 13, 14, 15)
    sizes: tuple[int, ...] = (20, 64, 128, 256)
    size_users: int = 5
    count: int = 2
    seed: int = 0
    map_path: str = str(DEFAULT_MAP)
    size_map_path: str = str(DEFAULT_SIZE_MAP)
    corner_cutting: bool = False
    solvers: tuple[str, ...] = FAMILIES
    dp_max_users: int = DEFAULT_MAX_USERS
    ortools_limits: tuple[float, ...] = (0.1, 1.0, 5.0)
    cpsat_limit: float = 10.0
    reference_limit: float = 30.0
    size_ortools_limit: float = 1.0
    dlaco_max_users: int = 50
    dlaco_default_max_users: int = 10
    ompl_sizes: tuple[int, ...] = (20, 64, 128)
    ompl_spec: str = "ompl:planner=bitstar,time=1"
    random_sizes: tuple[int, ...] = (20,)
    workers: int = 2
    time_limit: float = 900.0
    dp_probe: bool = True
    dp_probe_min_users: int = 6  # below, the DP's buffers are a few KiB: not worth a process each

    def __post_init__(self) -> None:
        unknown = sorted(set(self.solvers) - set(FAMILIES))
        if unknown:
            raise LavpError(f"unknown solver family {unknown[0]!r} (choose from {', '.join(FAMILIES)})")
        for name in ("users", "dp_users", "sizes"):
            if any(v < (1 if name == "sizes" else 0) for v in getattr(self, name)):
                raise LavpError(f"{name} must be positive, got {list(getattr(self, name))}")
        if self.count < 1 or self.workers < 0:
            raise LavpError(f"count must be >= 1 and workers >= 0, got {self.count} and {self.workers}")


#: The full run behind results/scale/ (~15-25 min on 2 shared cores).
SCALE_FULL = ScaleConfig()


#: ``--quick``: about a minute on 2 cores; the same instances' first draws, fewer points and limits.
SCALE_QUICK = ScaleConfig(users=(1, 2, 5), dp_users=(8, 10), sizes=(20, 64), count=1, ortools_limits=(0.1, 1.0),
                          cpsat_limit=1.0, reference_limit=2.0, ompl_sizes=(20,),
                          ompl_spec="ompl:planner=bitstar,time=0.1", time_limit=300.0)


def users_instances(cfg: ScaleConfig) -> list[Instance]:
    """The users sweep: ``count`` instances per ``N`` in ``users`` and ``dp_users`` on the whole map.

    Each ``N`` has its own generator (seeded ``[seed, N]``), so asking for other ``N`` (or a
    larger ``count``) never changes an instance already benchmarked, and a resumed run finds it.
    """
    blocked = read_movingai(cfg.map_path)
    stem = Path(cfg.map_path).stem
    out = []
    for n in sorted(set(cfg.users) | set(cfg.dp_users)):
        meta = {"map": Path(cfg.map_path).name, "generator": {"seed": cfg.seed, "users": n, "experiment": "users"}}
        out += draw_set(blocked, n, cfg.count, (cfg.seed, n), f"users-{stem}-n{n:02d}", meta, cfg.corner_cutting)
    return out


def size_instances(cfg: ScaleConfig) -> list[Instance]:
    """The sizes sweep: ``count`` instances with ``size_users`` users on each centred crop of
    ``size_map_path``."""
    blocked = read_movingai(cfg.size_map_path)
    stem = Path(cfg.size_map_path).stem
    out = []
    for side in sorted(set(cfg.sizes)):
        crop, (x0, y0) = crop_center(blocked, side)
        meta = {"map": Path(cfg.size_map_path).name, "crop": {"x0": x0, "y0": y0, "side": side},
                "generator": {"seed": cfg.seed, "users": cfg.size_users, "experiment": "sizes"}}
        out += draw_set(crop, cfg.size_users, cfg.count, (cfg.seed, 1000 + side),
                     f"size{side:03d}-{stem}-n{cfg.size_users:02d}", meta, cfg.corner_cutting)
    return out


def scale_plan(cfg: ScaleConfig, users: list[Instance], sizes: list[Instance]) -> list[PlanEntry]:
    """The (solver spec, instances) pairs of ``bench scale``, restricted to ``cfg.solvers``."""
    fam = set(cfg.solvers)
    plan: list[PlanEntry] = []

    def add(spec: str, insts: Iterable[Instance]) -> None:
        insts = list(insts)
        if spec.partition(":")[0] in fam and insts:
            plan.append((spec, insts))

    big = [i for i in users if i.n_users > cfg.dp_max_users]
    add(exact_spec(cfg.dp_max_users), users)
    for limit in cfg.ortools_limits:
        add(f"ortools:time_limit={limit:g}", users)
    add(f"ortools:engine=cpsat,time_limit={cfg.cpsat_limit:g}", users)
    if cfg.reference_limit not in cfg.ortools_limits:
        add(f"ortools:time_limit={cfg.reference_limit:g}", big)
    add(DLACO_BIG_MAP, [i for i in users if i.n_users <= cfg.dlaco_max_users])
    add(DLACO_SEQUENCING, users)
    add("dlaco", [i for i in users if i.n_users <= cfg.dlaco_default_max_users])
    add(DLACO_OCTILE_BIG_MAP, [i for i in users if i.n_users <= cfg.dlaco_default_max_users])

    add(exact_spec(cfg.dp_max_users), sizes)
    add(f"ortools:time_limit={cfg.size_ortools_limit:g}", sizes)
    add("dlaco", sizes)
    add(DLACO_BIG_MAP, sizes)
    add(DLACO_OCTILE_BIG_MAP, sizes)
    add(DLACO_SEQUENCING, sizes)
    add("visibility", sizes)
    add(cfg.ompl_spec, [i for i in sizes if i.shape[0] in cfg.ompl_sizes])
    add("random", [i for i in sizes if i.shape[0] in cfg.random_sizes])
    return plan


def dp_probe(dist: np.ndarray, n_users: int) -> dict[str, Any]:
    """Run the exact DP once on ``dist`` and measure it: wall seconds, :mod:`tracemalloc` peak
    (numpy's buffers included) and the growth of the process's peak RSS (``ru_maxrss``).

    Meant for a fresh process (see :func:`_probe_in_subprocess`): ``ru_maxrss`` is a lifetime peak.
    """
    import resource
    import tracemalloc

    from lavp_bench.algorithms.sequencing import dp_value_dtype, solve_sequence_dp

    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    tracemalloc.start()
    t0 = time.perf_counter()
    cost, _ = solve_sequence_dp(dist, n_users)
    dp_s = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {"n_users": n_users, "states": 3 ** n_users, "dtype": dp_value_dtype(n_users), "dp_s": dp_s,
            "tracemalloc_peak_bytes": int(peak), "rss_peak_growth_bytes": int((rss1 - rss0) * 1024),
            "estimate_bytes": dp_memory_bytes(n_users), "cost": cost}


def _probe_in_subprocess(dist: np.ndarray, n_users: int) -> dict[str, Any]:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn")) as pool:
        return pool.submit(dp_probe, np.asarray(dist, dtype=np.float64), int(n_users)).result()


def _dp_memory(users: list[Instance], cfg: ScaleConfig, path: Path) -> dict[int, dict[str, Any]]:
    """DP measurements per N (first instance of each N up to ``dp_max_users``), cached in ``path``."""
    from lavp_bench.algorithms.paths import shortest_paths

    done: dict[int, dict[str, Any]] = {}
    if path.exists():
        done = {int(k): v for k, v in json.loads(path.read_text()).items()}
    firsts = {}
    for inst in users:
        if max(1, cfg.dp_probe_min_users) <= inst.n_users <= cfg.dp_max_users:
            firsts.setdefault(inst.n_users, inst)
    for n, inst in sorted(firsts.items()):
        if n in done and done[n].get("instance_hash") == inst.content_hash:
            continue
        rec = _probe_in_subprocess(shortest_paths(inst).dist, n)
        done[n] = {**rec, "instance": inst.name, "instance_hash": inst.content_hash}
        write_text(path, json.dumps({str(k): v for k, v in sorted(done.items())}, indent=1) + "\n")
    return {n: done[n] for n in firsts if n in done}


class Scale(driver.Experiment):
    """``bench scale`` as :class:`ScaleConfig` says."""

    name = "scale"

    def __init__(self, cfg: ScaleConfig, command: str) -> None:
        self.cfg, self.command = cfg, command
        self.workers, self.time_limit = cfg.workers, cfg.time_limit

    def instances(self) -> tuple[list[Instance], list[Instance]]:
        return users_instances(self.cfg), size_instances(self.cfg)

    def plan(self, instances: tuple[list[Instance], list[Instance]]) -> list[PlanEntry]:
        plan = scale_plan(self.cfg, *instances)
        if not plan:
            raise LavpError("nothing to run: no solver family of --solvers applies to the asked sweeps")
        return plan

    def after_runs(self, instances: tuple[list[Instance], list[Instance]], out: Path) -> dict[int, dict]:
        cfg = self.cfg
        return _dp_memory(instances[0], cfg, out / "dp_memory.json") if cfg.dp_probe and "exact" in cfg.solvers else {}

    def reports(self, done: driver.Finished) -> dict[str, Path]:
        return _scale_reports(done.rows, done.plan, self.cfg, done.extra, done.out, done.meta, self.command)


def run_scale(out: str | Path, cfg: ScaleConfig = SCALE_FULL, *, db: str | Path | None = None, progress: bool = True,
              command: str = "lavp-bench bench scale") -> driver.BenchResult:
    """Run (or resume) ``bench scale`` into ``db`` (default ``OUT/scale.db``) and write its tables
    and plots into ``out``: ``scale.md``, ``users.csv``, ``sizes.csv``, ``dp.csv``, ``ortools.csv``,
    ``growth.csv``, ``runs.csv`` and ``*.png``."""
    return driver.run_experiment(Scale(cfg, command), out, db=db, progress=progress)


def _is_users(r: Mapping[str, Any]) -> bool:
    return r["instance"].startswith("users-")


def _side(r: Mapping[str, Any]) -> int:
    return int(r["grid"].split("x")[0])


def _scale_reports(rows: Rows, plan: list[PlanEntry], cfg: ScaleConfig, dp_mem: dict[int, dict],
                   out: Path, meta: dict, command: str) -> dict[str, Path]:
    written: dict[str, Path] = {}
    order = driver.plan_order(plan)
    urows = [r for r in rows if _is_users(r)]
    srows = [r for r in rows if not _is_users(r)]
    written["runs.csv"] = write_csv(sorted(rows, key=driver.run_order), out / "runs.csv", RUNS_CSV_COLUMNS)
    parts = [bench_header("Cost growth: wall time and gap as users and the map grow", command, meta), _scale_setup(cfg)]

    # --- users
    if urows:
        h, t = grouped_table(urows, lambda r: r["n_users"], "N", order)
        written["users.csv"] = write_table_csv(out / "users.csv", h, t)
        parts.append(f"## Users sweep (whole {Path(cfg.map_path).stem} map, {urows[0]['grid']})\n\n"
                     + markdown_table(h, t))
        same = _same_distance(urows, DLACO_BIG_MAP, DLACO_SEQUENCING)
        if same:
            parts.append(f"DL-ACO with `{DLACO_BIG_MAP.partition(':')[2]}` gives exactly the distance of its sequencing "
                         f"layer alone (`paths=exact`) on {same[0]} of the {same[1]} instances both solved: with the exact "
                         "heuristic and the detour form the ants walk shortest paths, so at this scale DL-ACO's gap is "
                         f"its sequencing layer's. The `{DLACO_OCTILE_BIG_MAP.partition(':')[2]}` rows show the ants "
                         "with the octile heuristic.")
        written.update(_dp_section(urows, cfg, dp_mem, out, parts))
        written.update(_ortools_section(urows, cfg, out, parts))
        times = mean_series(urows, lambda r: r["n_users"], solver_time)
        p = line_plot(times, out / "time_vs_users.png", xlabel="number of users N", ylabel="solver time s (prep + solve)",
                  title=f"Time vs users ({Path(cfg.map_path).stem})", order=order)
        if p:
            written["time_vs_users.png"] = p
        gaps = mean_series(urows, lambda r: r["n_users"], lambda r: r.get("gap_pct"))
        p = line_plot(gaps, out / "gap_vs_users.png", xlabel="number of users N",
                  ylabel="gap % (proven N<=DP, else best-known)", title="Gap vs users", logy=False, order=order)
        if p:
            written["gap_vs_users.png"] = p
    # --- sizes
    if srows:
        h, t = grouped_table(srows, _side, "side", order)
        written["sizes.csv"] = write_table_csv(out / "sizes.csv", h, t)
        parts.append(f"## Map-size sweep (centred crops of {Path(cfg.size_map_path).stem}, N={cfg.size_users})\n\n"
                     "Grid solvers' gaps are against the grid optimum (exact DP); OMPL's against the continuous "
                     "optimum (visibility graph), the visibility row itself has gap 0 by definition.\n\n"
                     + markdown_table(h, t) + _ompl_note(srows))
        times = mean_series(srows, _side, solver_time)
        p = line_plot(times, out / "time_vs_size.png", xlabel="map side (cells)", ylabel="solver time s (prep + solve)",
                  title=f"Time vs map size (N={cfg.size_users})", order=order)
        if p:
            written["time_vs_size.png"] = p
        gaps = mean_series(srows, _side, lambda r: r.get("gap_pct"))
        p = line_plot(gaps, out / "gap_vs_size.png", xlabel="map side (cells)", ylabel="gap %",
                  title=f"Gap vs map size (N={cfg.size_users})", logy=False, order=order)
        if p:
            written["gap_vs_size.png"] = p
    # --- growth exponents
    gh, gt = _growth_table(urows, srows, order)
    if gt:
        written["growth.csv"] = write_table_csv(out / "growth.csv", gh, gt)
        parts.append("## Growth\n\nLeast-squares slope `k` of log(time) on log(N) (users sweep, N >= 2) and on "
                     "log(side) (map sweep): time ~ N^k. OR-Tools and OMPL are left out: OR-Tools searches until its "
                     "time limit, OMPL spends its time per pair on every pair without a straight line (see above). "
                     "The DP grows exponentially, see its per-user factor above.\n\n" + markdown_table(gh, gt))
    written.update(driver.write_markdown(out, "scale", parts))
    written.update(driver.write_meta(out, "scale", meta, cfg))
    return written


def _same_distance(rows: Rows, spec_a: str, spec_b: str) -> tuple[int, int] | None:
    """On how many instances two solver specs' ok runs (seed 0) have the same checked distance."""
    a, b = parse_spec(spec_a), parse_spec(spec_b)
    da = {(r["instance_hash"], r["instance"]): r["distance"] for r in rows
          if (r["solver"], r["params"] or "") == (a.name, a.params_str) and r["status"] == "ok" and r["seed"] == 0}
    db = {(r["instance_hash"], r["instance"]): r["distance"] for r in rows
          if (r["solver"], r["params"] or "") == (b.name, b.params_str) and r["status"] == "ok" and r["seed"] == 0}
    both = set(da) & set(db)
    if not both:
        return None
    return sum(abs(da[k] - db[k]) <= 1e-9 * max(1.0, db[k]) for k in both), len(both)


def _ompl_note(srows: list[Mapping[str, Any]]) -> str:
    """Where OMPL planned, how many pairs were straight segments, and why its time is what it is."""
    runs = [r for r in srows if r["solver"] == "ompl"]
    if not runs:
        return ""
    by: dict[int, list[Mapping[str, Any]]] = defaultdict(list)
    for r in runs:
        by[_side(r)].append(r)
    parts = []
    for side in sorted(by):
        stats = [r.get("stats") or {} for r in by[side]]
        direct = sum(s.get("n_direct", 0) for s in stats)
        pairs = sum(s.get("n_pairs", 0) for s in stats)
        ok = sum(r["status"] == "ok" for r in by[side])
        parts.append(f"side {side}: {ok}/{len(by[side])} ok, {direct} of {pairs} pairs straight segments")
    return ("\n\nOMPL: " + "; ".join(parts) + ". A pair with a straight segment is not planned; every other pair "
            "gets the planner's whole time per pair (BIT* is an anytime planner), so OMPL's time is about "
            "(pairs without a straight line) x (time per pair): it grows with N^2 pairs and with how built-up the "
            "map is, and a fixed time per pair stops sufficing on bigger maps (the `incomplete` rows).")


def _scale_setup(cfg: ScaleConfig) -> str:
    fam = set(cfg.solvers)
    notes = [
        f"Users sweep on `{Path(cfg.map_path).name}` (whole map), size sweep on centred crops of "
        f"`{Path(cfg.size_map_path).name}` (Moving AI street maps from OpenStreetMap), `corner_cutting: "
        f"{str(cfg.corner_cutting).lower()}`; {cfg.count} instance(s) per point, spots drawn in the largest "
        f"connected component (seed {cfg.seed}, one generator per N / size). One seed per stochastic solver.",
        f"Exact = exact path layer (numba Dijkstra) + DP, `max_users={cfg.dp_max_users}`: above it the run is "
        "`skipped` with the DP's size, and OR-Tools routing at "
        f"{cfg.reference_limit:g} s is the reference (gaps there are against the best-known value).",
        f"DL-ACO on the 256x256 map runs with `{DLACO_BIG_MAP.partition(':')[2]}`: with the paper's defaults "
        "(t_max=100 moves, inverse octile heuristic) ants leave long pairs unconnected on a 256x256 map "
        "(`incomplete`; the `dlaco (paper defaults)` rows show it). `dlaco paths=exact` is DL-ACO's "
        f"sequencing layer alone on the exact distances; `{DLACO_OCTILE_BIG_MAP.partition(':')[2]}` keeps the "
        "octile heuristic with the other big-map options.",
    ]
    if "ompl" in fam:
        notes.append(f"OMPL (`{cfg.ompl_spec}`) plans every needed spot pair, so it only runs on the maps of side "
                     f"{', '.join(map(str, cfg.ompl_sizes))}; its gap is against the visibility-graph optimum.")
    if "random" in fam:
        notes.append(f"The random walk runs on side {', '.join(map(str, cfg.random_sizes))} only.")
    notes.append("DQN is not run: it trains per instance (the paper's 3500 episodes take ~28 min on 20x20), which "
                 "a growth sweep over dozens of instances cannot afford.")
    return "## Setup\n\n" + "\n".join(f"- {n}" for n in notes)


def _dp_section(urows: list[Mapping[str, Any]], cfg: ScaleConfig, dp_mem: dict[int, dict], out: Path, parts: list[str]) -> dict:
    written: dict[str, Path] = {}
    exact = [r for r in urows if r["solver"] == "exact"]
    if not exact:
        return written
    by_n: dict[int, list[Mapping[str, Any]]] = defaultdict(list)
    for r in exact:
        by_n[r["n_users"]].append(r)
    header = ["N", "states 3^N", "status", "DP time s (mean)", "DP time s (max)", "path layer s", "probe DP s",
              "tracemalloc peak MiB", "RSS peak growth MiB", "estimate MiB", "note"]
    table, dp_time, mem = [], {}, {}
    mib = 2.0 ** 20
    for n in sorted(by_n):
        rs = by_n[n]
        ok = [r for r in rs if r["status"] == "ok"]
        probe = dp_mem.get(n, {})
        if ok:
            dp_time[n] = statistics.fmean(r["solve_s"] or 0.0 for r in ok)
        if probe:
            mem[n] = probe["tracemalloc_peak_bytes"]
        table.append([n, f"{3 ** n:.3g}" if n > 12 else 3 ** n, "ok" if len(ok) == len(rs) else status_note(rs),
                      fmt_s(dp_time.get(n)), fmt_s(max((r["solve_s"] or 0.0) for r in ok) if ok else None),
                      fmt_s(mean([r["prep_s"] or 0.0 for r in ok])), fmt_s(probe.get("dp_s")),
                      fmt_s(probe["tracemalloc_peak_bytes"] / mib) if probe else "",
                      fmt_s(probe["rss_peak_growth_bytes"] / mib) if probe else "",
                      fmt_s(dp_memory_bytes(n) / mib), first_message(rs)[:60]])
    written["dp.csv"] = write_table_csv(out / "dp.csv", header, table)
    text = ["## Where the DP ends",
            "DP time is the exact solver's `solve_s` in the sweep (the path layer is `prep_s`); memory is measured "
            "in a separate, fresh process per N (tracemalloc peak, and the growth of its peak RSS), next to "
            "`sequencing.dp_memory_bytes`' estimate.", markdown_table(header, table)]
    ok_ns = sorted(dp_time)
    if ok_ns:
        nmax = ok_ns[-1]
        tail = {n: t for n, t in dp_time.items() if n >= max(8, nmax - 5)}
        factor = per_step_factor(tail)
        mem_factor = per_step_factor({n: m for n, m in mem.items() if n >= max(8, nmax - 5)})
        nxt = nmax + 1
        s = (f"The DP proves the optimum up to N={nmax}: {dp_time[nmax]:.3g} s"
             + (f" and {mem[nmax] / mib:.0f} MiB measured peak" if nmax in mem else "") + ".")
        if factor:
            s += (f" Each further user multiplies the DP time by ~{factor:.2f} (fit over N={min(tail)}..{nmax})"
                  + (f" and its memory by ~{mem_factor:.2f}" if mem_factor else "") + f", so N={nxt} would take "
                  f"~{dp_time[nmax] * factor:.3g} s and ~{fmt_bytes(dp_memory_bytes(nxt))} (estimate).")
        skipped = [r for r in exact if r["status"] == "skipped"]
        if skipped:
            s += (f" The exact solver stops at max_users={cfg.dp_max_users}; above it, e.g. "
                  f"N={min(r['n_users'] for r in skipped)}: \"{skipped[0]['message']}\". OR-Tools takes over there.")
        text.append(s)
    parts.append("\n\n".join(text))
    if dp_time or mem:
        plt = pyplot()
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4.2))
        if dp_time:
            xs = sorted(dp_time)
            a1.plot(xs, [dp_time[x] for x in xs], marker="o", label="DP time (sweep)")
        pt = {n: p["dp_s"] for n, p in dp_mem.items()}
        if pt:
            xs = sorted(pt)
            a1.plot(xs, [pt[x] for x in xs], marker="x", ls="--", label="DP time (memory probe)")
        a1.set(xscale="log", yscale="log", xlabel="number of users N", ylabel="seconds", title="DP time")
        if mem:
            xs = sorted(mem)
            a2.plot(xs, [mem[x] / mib for x in xs], marker="o", label="tracemalloc peak")
            a2.plot(xs, [dp_mem[x]["rss_peak_growth_bytes"] / mib for x in xs], marker="s", ls=":",
                    label="RSS peak growth")
        est_ns = sorted(set(list(mem) + [n for n in range(max(1, min(by_n)), cfg.dp_max_users + 2)]))
        a2.plot(est_ns, [dp_memory_bytes(n) / mib for n in est_ns], ls="--", color="gray", label="estimate")
        a2.set(xscale="log", yscale="log", xlabel="number of users N", ylabel="MiB", title="DP memory")
        for a in (a1, a2):
            a.grid(alpha=0.3, which="both")
            a.legend(fontsize=7)
        fig.tight_layout()
        with atomic_output(out / "dp.png", what="figure") as tmp:
            fig.savefig(tmp, dpi=110, format="png")
        plt.close(fig)
        written["dp.png"] = out / "dp.png"
    return written


def _ortools_section(urows: list[Mapping[str, Any]], cfg: ScaleConfig, out: Path, parts: list[str]) -> dict:
    written: dict[str, Path] = {}
    orows = [r for r in urows if r["solver"] == "ortools"]
    if not orows:
        return written
    labels = sorted({row_label(r) for r in orows}, key=lambda s: (("cpsat" in s), float(s.split()[2])))
    by: dict[tuple[int, str], list[Mapping[str, Any]]] = defaultdict(list)
    for r in orows:
        by[(r["n_users"], row_label(r))].append(r)
    ns = sorted({r["n_users"] for r in orows})
    header = ["N", "gap vs", *labels]
    table = []
    for n in ns:
        kinds = {r["optimum_kind"] for r in urows if r["n_users"] == n and r.get("optimum_kind")}
        line: list[Any] = [n, "/".join(sorted(kinds))]
        for label in labels:
            rs = by.get((n, label), [])
            ok = [r for r in rs if r["status"] == "ok" and r.get("gap_pct") is not None]
            if not rs:
                line.append("")
            elif not ok:
                line.append(status_note(rs))
            else:
                gaps = [r["gap_pct"] for r in ok]
                at = sum(g <= GAP_EPS for g in gaps)
                fail = f", {status_note(rs)}" if len(ok) < len(rs) else ""
                line.append(f"{statistics.fmean(gaps):.2f} / {max(gaps):.2f} ({at}/{len(rs)} opt{fail})")
        table.append(line)
    written["ortools.csv"] = write_table_csv(out / "ortools.csv", header, table)
    text = ["## OR-Tools gap vs time limit",
            "Each cell: mean / max gap % over the instances (how many at the optimum). For N up to the DP's limit "
            "the gap is against the proven optimum; beyond it against the best value any reference run found "
            "(best-known). Routing uses its whole time limit. CP-SAT stops early once it solves its integer-scaled "
            "model to optimality, but on grid costs (`a + b*sqrt(2)`, not integral when scaled) that gives a bound, "
            "not a proof.",
            markdown_table(header, table)]
    proven_ns = [n for n in ns if any(r["n_users"] == n and r.get("optimum_kind") == "proven" for r in orows)]
    routing = [lb for lb in labels if "routing" in lb]
    if proven_ns and routing:
        parts_s = []
        for lb in routing:
            gaps = [r["gap_pct"] for r in orows if row_label(r) == lb and r["n_users"] in proven_ns
                    and r["status"] == "ok" and r.get("gap_pct") is not None]
            if gaps:
                parts_s.append(f"{lb.split(' ', 2)[2]}: mean {statistics.fmean(gaps):.2f} %, max {max(gaps):.2f} %")
        text.append(f"On the DP-proven instances (N = {', '.join(map(str, proven_ns))}), routing gaps by time limit - "
                    + "; ".join(parts_s) + ".")
    parts.append("\n\n".join(text))
    # N < 5 is solved at every limit; the best-known points of larger N include the reference run itself
    series: dict[str, dict[float, float]] = {}
    plot_order: dict[str, int] = {}
    for n in (n for n in ns if n >= 5):
        pts = {}
        for lb in routing:
            gaps = [r["gap_pct"] for r in by.get((n, lb), []) if r["status"] == "ok" and r.get("gap_pct") is not None]
            if gaps:
                pts[float(lb.split()[2])] = statistics.fmean(gaps)
        if len(pts) > 1:
            label = f"N={n}" + ("" if n in proven_ns else " (vs best-known)")
            series[label] = pts
            plot_order[label] = n
    cpsat = [lb for lb in labels if "cpsat" in lb]

    def add_cpsat(ax) -> None:
        for lb in cpsat:
            limit = float(lb.split()[2])
            for n in (n for n in ns if n >= 5):
                gaps = [r["gap_pct"] for r in by.get((n, lb), [])
                        if r["status"] == "ok" and r.get("gap_pct") is not None]
                if gaps:
                    ax.scatter([limit], [statistics.fmean(gaps)], marker="x", color="black", s=18)
                    ax.annotate(f"cpsat N={n}", (limit, statistics.fmean(gaps)), fontsize=6)

    p = line_plot(series, out / "ortools_gap_vs_limit.png", xlabel="OR-Tools routing time limit s", ylabel="mean gap %",
              title="OR-Tools routing gap vs time limit (x: CP-SAT)", logy=False, extra=add_cpsat, order=plot_order)
    if p:
        written["ortools_gap_vs_limit.png"] = p
    return written


def _growth_table(urows: list[Mapping[str, Any]], srows: list[Mapping[str, Any]], order: dict[str, int]) -> tuple[list[str], list[list[Any]]]:
    header = ["solver", "sweep", "points", "range", "k (time ~ x^k)", "time at smallest s", "time at largest s"]
    table = []
    for name, rows, xkey, lo in (("users", urows, lambda r: r["n_users"], 2), ("sizes", srows, _side, 1)):
        # OR-Tools and OMPL spend a fixed budget (per run, per planned pair): their times are not a growth
        # the DP is exponential in N: its per-user factor is in the DP section
        skip = ("ortools", "ompl", "exact") if name == "users" else ("ortools", "ompl")
        series = mean_series([r for r in rows if r["solver"] not in skip], xkey, solver_time)
        for label in sorted(series, key=lambda s: (order.get(s, 99), s)):
            pts = {x: y for x, y in series[label].items() if x >= lo}
            k = growth_exponent(pts)
            if k is None:
                continue
            xs = sorted(pts)
            table.append([label, name, len(pts), f"{xs[0]:g}..{xs[-1]:g}", f"{k:.2f}", fmt_s(pts[xs[0]]), fmt_s(pts[xs[-1]])])
    return header, table
