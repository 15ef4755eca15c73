"""Tests of what makes lavp-bench usable outside its repository: --version and the shipped instance
sets (package data)."""

from __future__ import annotations

import glob
import tomllib
from pathlib import Path

import pytest
from helpers import run_cli

REPO = Path(__file__).resolve().parents[1]


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        run_cli(capsys, "--version")
    assert e.value.code == 0 and capsys.readouterr().out.strip().startswith("lavp-bench 0.")


def test_shipped_instances_are_package_data():
    from lavp_bench.sets.shipped import DEFAULT_MAP, DEFAULT_SIZE_MAP, DEFAULT_TSPPD, shipped_instances

    assert DEFAULT_MAP.exists() and DEFAULT_SIZE_MAP.exists() and any(DEFAULT_TSPPD.glob("*.json"))
    data = REPO / "lavp_bench" / "data" / "instances"
    assert data.is_dir() and data.resolve() == (REPO / "instances").resolve() == shipped_instances().resolve()
    globs = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["lavp_bench"]
    packaged = {Path(f).resolve() for g in globs for f in glob.glob(str(REPO / "lavp_bench" / g), recursive=True)}
    needed = {p.resolve() for p in (REPO / "instances").rglob("*") if p.is_file()}
    assert needed and needed <= packaged, sorted(map(str, needed - packaged))[:5]
