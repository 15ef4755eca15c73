"""lavp-bench: a benchmarking suite for long-range autonomous valet parking (LAVP).

The Python API mirrors the CLI::

    import lavp_bench as lb
    inst = lb.load_instance("instances/paper/fig5/fig5a-empty.json")
    lb.solver_names()                                  # what can run
    res = lb.solve(inst, "dlaco:ants=20", seed=0)      # one checked run
    lb.check_route(inst, res.walk)                     # the route check, on any walk
    lb.run_sweep([inst], ["exact", "random"], "runs.db", seeds=3)
    lb.build_reports("runs.db", csv_path="runs.csv", markdown_path="runs.md", plots_dir="plots", html_path="runs.html")
    df = lb.read_runs("runs.db")                       # pandas DataFrame, one row per run

Importing it registers the Gymnasium environment ``lavp/ValetParking-v0``.
"""

from __future__ import annotations

from lavp_bench.harness import RunResult, SweepSummary, run_sweep, solve
from lavp_bench.harness.record import RunRecord
from lavp_bench.harness.store import ResultStore
from lavp_bench.model.errors import (
    InstanceError,
    LavpError,
    SolverSpecError,
    StoreError,
)
from lavp_bench.model.instance import (
    Instance,
    User,
    load_instance,
    load_instances,
    parse_instance,
)
from lavp_bench.model.route import RouteCheck, check_route
from lavp_bench.model.solver import (
    Solver,
    SolverOutput,
    SolverSpec,
    get_solver_class,
    parse_spec,
    solver_names,
)
from lavp_bench.reports.build import build_reports
from lavp_bench.reports.frame import read_runs
from lavp_bench.sets.generate import generate_set

__all__ = [
    "Instance", "InstanceError", "LavpError", "ResultStore", "RouteCheck", "RunRecord", "RunResult", "Solver", "SolverOutput",
    "SolverSpec", "SolverSpecError", "StoreError", "SweepSummary", "User", "build_reports", "check_route",
    "generate_set", "get_solver_class", "load_instance", "load_instances", "parse_instance", "parse_spec",
    "read_runs", "run_sweep", "solve", "solver_names",
]

from lavp_bench.rl.env import LAVPEnv, register_envs  # noqa: E402  (registers lavp/ValetParking-v0 with Gymnasium)

register_envs()
__all__ += ["LAVPEnv"]
