"""Shared fixtures (the helpers they use are in ``helpers.py``)."""

from __future__ import annotations

import pytest
from helpers import EMPTY5, make_grid

from lavp_bench.model.instance import Instance


@pytest.fixture
def empty5() -> Instance:
    """5x5 empty grid, IS [0,0], CP [4,4]; P1 [0,2], D1 [2,2], P2 [4,0], D2 [4,2]."""
    return make_grid(EMPTY5, (0, 0), (4, 4), [((0, 2), (2, 2)), ((4, 0), (4, 2))], name="empty5")


@pytest.fixture
def tiny_set() -> list[Instance]:
    """Three small instances (5x5 and 6x6, 1-2 users) for sweeps: quick for the random solver."""
    return [
        make_grid(EMPTY5, (0, 0), (4, 4), [((0, 4), (4, 0))], name="t-a"),
        make_grid([".....", ".###.", ".....", ".#.#.", "....."], (0, 0), (4, 4),
                  [((2, 2), (4, 0)), ((0, 4), (2, 0))], name="t-b"),
        make_grid(["......"] * 6, (5, 0), (0, 5), [((3, 3), (1, 1))], name="t-c"),
    ]


@pytest.fixture
def fake_solvers(monkeypatch):
    """Register tests/fake_core_solvers.py's solvers for this test only (in a copy of the registry)."""
    import fake_core_solvers

    from lavp_bench.model import solver

    monkeypatch.setattr(solver, "_REGISTRY", dict(solver._REGISTRY))
    for cls in fake_core_solvers.FAKES:
        solver.register(cls)
    return fake_core_solvers
