"""Tests of what makes lavp-bench usable outside its repository and from scripts: --version, shipped
instance sets (package data), run --config, the __main__-guard message, worker warm-up, Table II's
millisecond times, portable model paths, quiet progress bars, numbered route maps and show's seed."""

from __future__ import annotations

import glob
import json
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from conftest import make_grid, run_cli

from lavp_bench.harness.config import load_sweep_config, stored_sweep_config
from lavp_bench.harness.store import ResultStore
from lavp_bench.harness.tasks import portable_spec
from lavp_bench.model.errors import LavpError
from lavp_bench.model.solver import parse_spec
from lavp_bench.reports.stats import fmt_time
from lavp_bench.reports.tables import solver_label

REPO = Path(__file__).resolve().parents[1]


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        run_cli(capsys, "--version")
    assert e.value.code == 0 and capsys.readouterr().out.strip().startswith("lavp-bench 0.")


def test_shipped_instances_are_package_data():
    from lavp_bench.experiments.common import DEFAULT_MAP, DEFAULT_SIZE_MAP, DEFAULT_TSPPD, shipped_instances

    assert DEFAULT_MAP.exists() and DEFAULT_SIZE_MAP.exists() and any(DEFAULT_TSPPD.glob("*.json"))
    data = REPO / "lavp_bench" / "data" / "instances"
    assert data.is_dir() and data.resolve() == (REPO / "instances").resolve() == shipped_instances().resolve()
    globs = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["lavp_bench"]
    packaged = {Path(f).resolve() for g in globs for f in glob.glob(str(REPO / "lavp_bench" / g), recursive=True)}
    needed = {p.resolve() for p in (REPO / "instances").rglob("*") if p.is_file()}
    assert needed and needed <= packaged, sorted(map(str, needed - packaged))[:5]


def test_run_config(tmp_path, capsys, tiny_set):
    sets = tmp_path / "sets"
    for inst in tiny_set:
        inst.save(sets / f"{inst.name}.json")
    (tmp_path / "sweep.toml").write_text('instances = ["sets"]\nsolvers = ["random:walks=3"]\nseeds = [0, 2]\n'
                                         'time_limit = 30\nworkers = 0\ndb = "out/runs.db"\n')
    rc, out, err = run_cli(capsys, "run", "--config", tmp_path / "sweep.toml", "--no-progress")
    assert rc == 0, err
    assert out.strip() == f"6 runs planned, 0 already in {tmp_path / 'out' / 'runs.db'}, ran 6: 6 ok"
    with ResultStore(tmp_path / "out" / "runs.db", create=False) as s:
        assert sorted({r["seed"] for r in s.rows()}) == [0, 2]
        cfg = stored_sweep_config(s)
    assert cfg["text"].startswith("instances") and cfg["resolved"]["seeds"] == [0, 2]
    assert cfg["resolved"]["solvers"] == ["random:walks=3"]
    # a flag wins over the file
    rc, out, _ = run_cli(capsys, "run", "--config", tmp_path / "sweep.toml", "--seeds", "1", "--no-progress")
    assert rc == 0 and out.startswith("3 runs planned, 3 already")
    (tmp_path / "bad.toml").write_text('solver = ["x"]\n')
    with pytest.raises(LavpError, match="unknown key"):
        load_sweep_config(tmp_path / "bad.toml")
    rc, _, err = run_cli(capsys, "run", "--solver", "random")
    assert rc == 2 and "run needs PATH" in err and "--db" in err


def test_sweep_without_main_guard_says_what_to_add(tmp_path, tiny_set):
    inst = tiny_set[0].save(tmp_path / "a.json")
    script = tmp_path / "noguard.py"
    script.write_text("import lavp_bench as lb\n"
                      f"lb.run_sweep(lb.load_instances([{str(inst)!r}]), ['random:walks=2'], {str(tmp_path / 'r.db')!r}, "
                      "workers=1, progress=False)\n")
    p = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=tmp_path,
                       env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"})
    assert p.returncode != 0
    last = p.stderr.strip().splitlines()[-1]
    assert last.startswith("lavp_bench.model.errors.LavpError: ") and 'wrap the call in `if __name__ == "__main__":`' in last
    assert "bootstrapping phase" not in p.stderr  # multiprocessing's own error no longer shows


def test_workers_warm_up_before_ready(tmp_path, tiny_set):
    from lavp_bench.harness import ProcessExecutor, run_sweep
    from lavp_bench.harness.warmup import WARMUP_SPECS, warm_up

    assert set(warm_up(["random"])) == {"random"} and warm_up(["random"]) == {}  # once per process
    assert {"exact", "dlaco", "ortools"} <= set(WARMUP_SPECS)
    ex = ProcessExecutor(1)
    run_sweep(tiny_set[:2], ["exact"], tmp_path / "r.db", executor=ex, progress=False)
    assert ex.warm_up == ("exact",)  # the families of the sweep
    with ResultStore(tmp_path / "r.db", create=False) as s:
        first = s.rows()[0]
    assert first["status"] == "ok" and first["prep_s"] < 0.25  # a cold worker's first exact prep: 0.3-1 s


def test_table2_times_in_ms_where_seconds_round_to_zero():
    assert fmt_time(0.0031) == "3.1 ms" and fmt_time(0.000412) == "0.412 ms" and fmt_time(1.234) == "1.23"
    assert fmt_time(None) == "" and fmt_time(0.0) == "0.00" and fmt_time(0.006) == "0.01"


def test_portable_model_paths(tmp_path):
    model = tmp_path / "proj" / "m" / "model.pt"
    model.parent.mkdir(parents=True)
    model.write_bytes((REPO / "results/dqn/model.pt").read_bytes())  # model= files are checked: a real one
    spec = parse_spec(f"dqn:model={model}")
    assert str(portable_spec(spec, tmp_path / "proj")) == "dqn:model=m/model.pt"
    assert portable_spec(spec, tmp_path / "elsewhere") is spec
    label = solver_label({"solver": "dqn", "params": f"model={model},preset=small"})
    assert label.startswith("dqn:model=model.pt#") and label.endswith(",preset=small") and str(tmp_path) not in label


def test_progress_bar_is_off_without_a_terminal():
    from lavp_bench.harness.sweep import _progress

    assert not sys.stderr.isatty()
    bar = _progress(3, True)
    assert bar.disable
    bar.close()


def test_route_map_numbers_the_visits(tmp_path):
    from lavp_bench.reports.draw import draw_instance, visit_events

    inst = make_grid(["......", ".##...", ".##.#.", "....#.", "......"], (0, 0), (4, 5),
                     [((0, 4), (3, 2)), ((4, 0), (2, 5))], name="drawn")
    walk = [(0, 0), (0, 1), (0, 2), (0, 3), (0, 4), (1, 3), (2, 3), (3, 2), (4, 1), (4, 0), (4, 1), (4, 2),
            (4, 3), (4, 4), (3, 5), (2, 5), (3, 5), (4, 5)]
    events = visit_events(inst, walk)
    assert events == ["P1", "D1", "P2", "D2"]
    svg = draw_instance(inst, tmp_path / "map.svg", routes={"r": walk}, fmt="svg").read_text()
    for k in range(1, 5):
        assert re.search(rf">\s*{k}\s*</text>", svg), k
    assert "visiting order" in svg


def test_show_names_the_seed(tmp_path, capsys, tiny_set):
    insts = tiny_set
    files = [i.save(tmp_path / "s" / f"{i.name}.json") for i in insts]
    db = tmp_path / "r.db"
    rc, _, err = run_cli(capsys, "run", tmp_path / "s", "--solver", "random:walks=4", "--seeds", "2", "--db", db,
                         "--workers", "0", "--no-progress")
    assert rc == 0, err
    rc, out, _ = run_cli(capsys, "show", files[1], "--db", db, "--out", tmp_path / "a.png")
    assert rc == 0 and "random:walks=4: drawing seed " in out and "shortest of 2 ok runs" in out
    rc, out, _ = run_cli(capsys, "show", files[1], "--db", db, "--seed", "1", "--out", tmp_path / "b.svg")
    assert rc == 0 and "drawing seed 1," in out and (tmp_path / "b.svg").read_text().lstrip().startswith("<?xml")
    json.dumps(out)
