"""`epdem sweep`: planning, seeds, one-line errors, and a real sweep on a 2-worker local Dask
cluster that is killed in the middle and restarted (the finished runs must not run again).

The sweep runs are 20-step runs of scenes/head-on.yaml without recording (about 30 s in all on
2 shared cores); the rest plans sweeps without running them.
"""
from __future__ import annotations

import csv
import importlib.util
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from epdem import cli, sweep
from epdem.sweep_worker import local_size, run_one

REPO = Path(__file__).resolve().parents[2]
HEAD_ON = str(REPO / "scenes" / "head-on.yaml")
HOPPER = str(REPO / "scenes" / "hopper.yaml")
POUR = str(REPO / "scenes" / "pour.yaml")


def plan_of(*argv):
    return sweep.make_plan(cli.build_parser().parse_args(["sweep", *map(str, argv), "--out", "unused"]))


def one_line_error(capsys, *argv) -> str:
    assert cli.main(["sweep", *map(str, argv)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("epdem: error: ") and "\n" not in err and "Traceback" not in err
    return err


def test_values_split_on_top_level_commas_only():
    assert sweep.split_top_level("[0,0,-9.81],[0,0,-5]") == ["[0,0,-9.81]", "[0,0,-5]"]
    assert sweep.split_top_level("0.3,'a,b',{x: [1, 2]}") == ["0.3", "'a,b'", "{x: [1, 2]}"]
    key, values = sweep.parse_vary("gravity=[0,0,-9.81],[0,0,-5]")
    assert key == "gravity" and values == [[0, 0, -9.81], [0, 0, -5]]
    assert sweep.parse_vary("dt=1e-5,auto")[1] == [1e-5, "auto"]  # the scene loader's numbers


def test_the_sweep_is_the_product_of_the_vary_lists_and_the_seeds():
    plan = plan_of(HOPPER, "--vary", "materials.beads.friction=0.2,0.4", "--vary", "gravity=[0,0,-9.81],[0,0,-5]",
                   "--seeds", 3, "--steps", 10)
    assert len(plan.runs) == 2 * 2 * 3 and len({r.id for r in plan.runs}) == 12
    assert plan.seed_keys == [("particles.0.seed", 1)]  # the hopper's generator has seed 1
    first = plan.runs[:3]
    assert [r.seed for r in first] == [0, 1, 2]
    assert [r.overrides[-1] for r in first] == ["particles.0.seed=1", "particles.0.seed=2", "particles.0.seed=3"]
    assert first[0].values == {"materials.beads.friction": 0.2, "gravity": [0, 0, -9.81]}
    # deterministic: the same command, the same runs; --threads changes no result, --steps does
    again = plan_of(HOPPER, "--vary", "materials.beads.friction=0.2,0.4", "--vary", "gravity=[0,0,-9.81],[0,0,-5]",
                    "--seeds", 3, "--steps", 10, "--threads", 2)
    assert [r.id for r in again.runs] == [r.id for r in plan.runs]
    longer = plan_of(HOPPER, "--vary", "materials.beads.friction=0.2,0.4", "--vary", "gravity=[0,0,-9.81],[0,0,-5]",
                     "--seeds", 3, "--steps", 20)
    assert not {r.id for r in longer.runs} & {r.id for r in plan.runs}
    # a value added to a --vary list keeps the ids of the runs there were
    wider = plan_of(HOPPER, "--vary", "materials.beads.friction=0.2,0.4,0.6", "--vary",
                    "gravity=[0,0,-9.81],[0,0,-5]", "--seeds", 3, "--steps", 10)
    assert {r.id for r in plan.runs} < {r.id for r in wider.runs}


def test_seed_keys(capsys):
    named = plan_of(POUR, "--seeds", 2, "--seed-key", "particles.0.seed")
    assert [r.overrides for r in named.runs] == [("particles.0.seed=3",), ("particles.0.seed=4",)]
    err = one_line_error(capsys, HEAD_ON, "--seeds", 2, "--out", "x")
    assert "--seeds" in err and "no generator" in err and "--seed-key" in err
    err = one_line_error(capsys, POUR, "--seeds", 2, "--seed-key", "duration", "--out", "x")
    assert "--seed-key duration" in err
    err = one_line_error(capsys, HOPPER, "--seeds", 2, "--vary", "particles.0.seed=1,2", "--out", "x")
    assert "particles.0.seed" in err


def test_a_bad_vary_key_or_value_is_one_line_before_anything_runs(capsys, tmp_path):
    out = tmp_path / "sweep"
    err = one_line_error(capsys, HEAD_ON, "--vary", "materials.aluminium.frition=0.1,0.2", "--out", out)
    assert "frition" in err and "friction" in err  # the key, and the suggestion
    err = one_line_error(capsys, HEAD_ON, "--vary", "materials.aluminium.friction=0.1,-1", "--out", out)
    assert "friction=-1" in err  # the run whose value is bad
    err = one_line_error(capsys, HEAD_ON, "--vary", "materials.aluminium.friction=0.1,,0.2", "--out", out)
    assert "empty value" in err
    err = one_line_error(capsys, HEAD_ON, "--vary", "friction", "--out", out)
    assert "KEY=V1,V2" in err
    assert not out.exists()


def test_a_missing_dask_is_one_line(capsys, monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "distributed", None)  # what `import distributed` sees without it
    err = one_line_error(capsys, HEAD_ON, "--vary", "materials.aluminium.friction=0.1,0.2", "--out", tmp_path)
    assert 'pip install "dask[distributed]"' in err


def test_local_cluster_size_never_stacks_threads():
    assert local_size(None, None, cores=8, runs=100) == (8, 1)
    assert local_size(None, 3, cores=8, runs=100) == (2, 3)
    assert local_size(2, None, cores=8, runs=100) == (2, 4)
    assert local_size(None, None, cores=8, runs=3) == (3, 1)
    with pytest.raises(sweep.UserError, match="share cores"):
        local_size(4, 4, cores=8, runs=100)


def test_the_seeds_spread_in_the_plot_data():
    plan = plan_of(HOPPER, "--vary", "materials.beads.friction=0.2,0.4", "--seeds", 3)
    rates = [1.0, 2.0, 6.0, 10.0, 11.0, 15.0]
    results = {r.id: dict(status="completed", discharge=dict(steady_rate_kg_s=y)) for r, y in zip(plan.runs, rates)}
    results[plan.runs[5].id]["status"] = "failed"  # failed runs stay out of the plot
    groups = sweep.metric_groups(plan, results, "discharge.steady_rate_kg_s", "materials.beads.friction")
    assert groups == {(): {"0.2": [1.0, 2.0, 6.0], "0.4": [10.0, 11.0]}}
    header, rows = sweep.results_table(plan, results)
    assert header[:6] == ["run", "materials.beads.friction", "seed", "status", "wall_s", "error"]
    assert [row[2] for row in rows] == [0, 1, 2, 0, 1, 2]


def test_a_varied_key_keeps_its_column_when_the_summary_has_a_field_of_that_name():
    plan = plan_of(HEAD_ON, "--vary", "dt=auto,1.0e-7")
    results = {r.id: dict(status="completed", dt=5.7e-7 if r.values["dt"] == "auto" else 1e-7) for r in plan.runs}
    header, rows = sweep.results_table(plan, results)
    assert [row[header.index("dt")] for row in rows] == ["auto", 1e-7]
    assert [row[header.index("summary.dt")] for row in rows] == [5.7e-7, 1e-7]


def test_a_failed_run_is_recorded_with_its_one_line_error(tmp_path):
    task = dict(id="x", scene=str(tmp_path / "missing.yaml"), overrides=[], run_args=["--steps", "1"],
                threads=1, cpu_sets=None, folder=str(tmp_path / "runs" / "x"))
    summary = run_one(task)
    assert summary["status"] == "failed"
    assert "missing.yaml: scene file not found" in summary["error"] and "\n" not in summary["error"]
    saved = (tmp_path / "runs" / "x" / "summary.json").read_text()
    assert '"status": "failed"' in saved and not list((tmp_path / "runs" / "x").glob("*.tmp"))


def _env(cache=None):
    """The sweep's environment; ``cache``: a Taichi offline cache of its own, for a sweep that is
    killed (a process killed while it holds the cache's lock file leaves it behind, and later runs
    warn on stderr until one finds no other epdem process using the folder and removes it)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    if cache is not None:
        env["EPDEM_TAICHI_CACHE"] = str(cache)
    return env


@pytest.mark.skipif(importlib.util.find_spec("distributed") is None, reason="needs dask[distributed] (the test extra)")
@pytest.mark.slow
def test_a_sweep_killed_in_the_middle_and_restarted_repeats_no_finished_run(tmp_path):
    """2 × 2 runs of head-on on a 2-worker local cluster: killed (with its runs, as a lost node would
    be) once a run has finished, then restarted: 4 rows, the finished runs untouched. The values
    reach the runs: the auto dt follows t_c ∝ E^(-2/5) (Hertz), the kinetic energy ½ m Σ v²."""
    out = tmp_path / "sweep"
    argv = [sys.executable, "-m", "epdem.cli", "sweep", HEAD_ON,
            "--vary", "materials.aluminium.youngs_modulus=70e9,35e9", "--vary", "particles.0.velocity=[1,0,0],[2,0,0]",
            "--steps", "20", "--no-record", "--workers", "2", "--metric", "energy.kinetic", "--out", str(out)]
    first = subprocess.Popen(argv, cwd=tmp_path, env=_env(tmp_path / "ticache"), start_new_session=True,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 240
    while not list(out.glob("runs/*/summary.json")) and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    os.killpg(first.pid, signal.SIGKILL)
    first.wait()
    finished = {p: (p.stat().st_ino, p.stat().st_mtime_ns) for p in out.glob("runs/*/summary.json")}
    assert 1 <= len(finished) < 4, f"{len(finished)} runs had finished when the sweep was killed"

    again = subprocess.run(argv, cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=240)
    assert again.returncode == 0, again.stdout[-2000:] + again.stderr[-2000:]
    assert f"4 runs, {len(finished)} already done, {4 - len(finished)} to run" in again.stdout
    assert {p: (p.stat().st_ino, p.stat().st_mtime_ns) for p in finished} == finished
    with open(out / "results.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 and {r["status"] for r in rows} == {"completed"}
    assert (out / "energy.kinetic.png").exists()
    assert not list(out.rglob("*.tmp"))
    for path in out.glob("runs/*/summary.json"):  # each run on one CPU of its own worker's (2 workers × 1)
        meta = json.loads(path.read_text())["sweep"]
        assert meta["threads"] == 1 and len(meta["cpus"]) == 1

    mass = 2700 * 4 / 3 * math.pi * 0.005**3
    dt = {}
    for r in rows:
        v0 = {"[1, 0, 0]": 1.0, "[2, 0, 0]": 2.0}[r["particles.0.velocity"]]
        assert float(r["energy.kinetic"]) == pytest.approx(0.5 * mass * (v0**2 + 1.0), rel=1e-12)
        dt.setdefault(float(r["materials.aluminium.youngs_modulus"]), set()).add(float(r["dt"]))
    assert all(len(v) == 1 for v in dt.values())
    assert dt[35e9].pop() / dt[70e9].pop() == pytest.approx(2**0.4, rel=1e-9)

    done = subprocess.run(argv, cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and "4 already done, 0 to run" in done.stdout
