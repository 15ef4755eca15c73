"""Every registered solver, as a plug-in would be treated: its declarations parse and one run on a tiny
grid and a tiny cost-matrix instance passes the route check (or is skipped where it does not apply)."""

from __future__ import annotations

import pytest
from helpers import make_grid, make_matrix

from lavp_bench.harness.sweep import solve
from lavp_bench.harness.warmup import warmup_specs
from lavp_bench.model.solver import get_solver_class, parse_spec, solver_names
from lavp_bench.reports.regression import parse_tolerance

GRID = make_grid(["....", ".#..", "....", "...."], (0, 0), (3, 3), [((0, 3), (3, 0))], name="every-grid")
# IS 0, P1 1, D1 2, CP 3: the only feasible order is 0-1-2-3, cost 2 + 3 + 1 = 6
MATRIX = make_matrix([[0, 2, 9, 9], [2, 0, 3, 9], [9, 3, 0, 1], [9, 9, 1, 0]], 0, 3, [(1, 2)], name="every-matrix")
# grid: 3 cells IS -> P1, a free diagonal of 3 cells P1 -> D1, 3 cells D1 -> CP (no shorter polyline either)
OPTIMUM = {"every-grid": 6 + 3 * 2 ** 0.5, "every-matrix": 6.0}


def cheap_spec(name: str) -> str:
    """The solver's warm-up spec (a cheap run by its own account), else its first regression spec."""
    cls = get_solver_class(name)
    spec = next(iter(warmup_specs(name)), None)
    if spec is None and cls.regression_specs:
        spec = f"{name}:{cls.regression_specs[0]}"
    return spec or name


@pytest.mark.parametrize("name", solver_names())
def test_declarations(name):
    cls = get_solver_class(name)
    parse_tolerance(cls.regression_tolerance)
    for options in cls.regression_specs:
        spec = parse_spec(f"{name}:{options}" if options else name)
        assert cls.label(spec.params_str).startswith(name)
    assert cls.label("").startswith(name)
    assert cls.colour is None or (cls.colour.startswith("#") and len(cls.colour) == 7)


@pytest.mark.slow  # trains a small DQN and loads every solver: ~1 min on a shared 2-core machine
@pytest.mark.parametrize("instance", [GRID, MATRIX], ids=["grid", "matrix"])
@pytest.mark.parametrize("name", solver_names())
def test_every_solver_runs(name, instance):
    spec = parse_spec(cheap_spec(name))
    applies = spec.build().applies_to(instance)
    result = solve(instance, spec, seed=0, time_limit=60)
    row = result.row
    if not applies:
        assert row["status"] == "skipped"
        return
    assert row["status"] in ("ok", "incomplete"), row.get("message")
    if row["status"] == "ok":
        assert row["distance"] >= OPTIMUM[instance.name] - 1e-9
        if row.get("proven_optimal"):
            assert row["distance"] == pytest.approx(OPTIMUM[instance.name], abs=1e-9)
