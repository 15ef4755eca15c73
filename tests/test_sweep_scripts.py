"""Tests of running sweeps from configs and scripts: run --config, the __main__-guard message, worker
warm-up, portable model paths and quiet progress bars."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from helpers import run_cli

from lavp_bench.harness.config import load_sweep_config, stored_sweep_config
from lavp_bench.harness.store import ResultStore
from lavp_bench.harness.tasks import portable_spec
from lavp_bench.model.errors import LavpError
from lavp_bench.model.solver import parse_spec
from lavp_bench.reports.tables import solver_label

REPO = Path(__file__).resolve().parents[1]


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
    from lavp_bench.harness.warmup import warm_up, warmup_specs

    assert set(warm_up(["random"])) == {"random"} and warm_up(["random"]) == {}  # once per process
    assert all(warmup_specs(f) for f in ("exact", "dlaco", "ortools")) and warmup_specs("dqn") == ()
    assert warmup_specs("exact") == ("exact", "exact:reduced_users=0")  # both bound-set kernels
    ex = ProcessExecutor(1)
    run_sweep(tiny_set[:2], ["exact"], tmp_path / "r.db", executor=ex, progress=False)
    assert ex.warm_up == ("exact",)  # the families of the sweep
    with ResultStore(tmp_path / "r.db", create=False) as s:
        first = s.rows()[0]
    assert first["status"] == "ok" and first["prep_s"] < 0.25  # a cold worker's first exact prep: 0.3-1 s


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
