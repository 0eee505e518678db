"""End-to-end tests of the `epdem` command line (each run in a subprocess).

Every shipped scene in scenes/ gets a short headless smoke run; the user-error
paths must print one line and exit 2; interruption (SIGTERM / SIGINT) and a
refused time step must still leave a valid recording and state. Runs are kept
to a few hundred steps (the whole file takes ~1.5–2 min on 2 cores once the
Taichi kernel cache is warm; the first run after a kernel edit compiles).
"""
from __future__ import annotations

import csv
import json
import math
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from cli_support import REPO, assert_one_line_error, check_recording, check_state, cli_env, epdem
from epdem.kernels.model_names import MODEL_NAMES
from epdem.recording import verify_rrd

SCENES = sorted((REPO / "scenes").glob("*.yaml"))
CONTACT_COLUMNS = ["overlap", "tangential", "normal_force", "tangential_force", "q_star", "p_max", "delta_p",
                   "normal_branch", "tangential_branch"]
CONTACT_MODELS = MODEL_NAMES
SMOKE_STEPS = 300


def _finite(x):
    return isinstance(x, (int, float)) and math.isfinite(x)


# ---------------------------------------------------------------- smoke runs
def test_scenes_are_shipped():
    names = {p.stem for p in SCENES}
    assert {"hopper", "impact-wall", "head-on", "oblique-impact", "chute"} <= names, names


@pytest.mark.parametrize("scene", SCENES, ids=lambda p: p.stem)
def test_smoke_run_every_scene(scene, tmp_path):
    rrd, summ, state = tmp_path / "run.rrd", tmp_path / "summary.json", tmp_path / "state.npz"
    res = epdem("run", scene, "--steps", SMOKE_STEPS, "--rrd", rrd, "--summary", summ, "--state", state,
                cwd=tmp_path, check=0)
    assert "Traceback" not in res.stderr
    assert "completed:" in res.stdout

    check_recording(rrd)

    s = json.loads(summ.read_text())
    assert s["status"] == "completed"
    assert s["contact_model"] in CONTACT_MODELS
    assert s["n_particles"] > 0
    assert _finite(s["dt"]) and 0 < s["dt"] < 1e-3
    assert abs(s["steps"] - SMOKE_STEPS) <= 1, s["steps"]
    assert s["simulated_time"] == pytest.approx(s["steps"] * s["dt"], rel=1e-6)
    assert _finite(s["energy"]["kinetic"]) and s["energy"]["kinetic"] >= 0
    assert _finite(s["energy"]["potential"])
    assert _finite(s["max_overlap_ratio"]) and 0 <= s["max_overlap_ratio"] < 0.1
    assert 0 <= s["max_contacts_per_particle"] <= 16
    assert 0 <= s["removed_particles"] <= s["n_particles"]
    assert s["wall_time_s"] > 0 and _finite(s["particle_steps_per_second"])
    assert s["recording"]["bytes"] > 0

    st = check_state(state)
    assert int(st["step"]) == s["steps"]
    assert float(st["time"]) == pytest.approx(s["simulated_time"])
    assert 0 < len(st["id"]) <= s["n_particles"] + int(np.sum(st.get("frozen", 0)))
    assert len(np.unique(st["id"])) == len(st["id"])


# -------------------------------------------------------------- schema errors
def _bad_scene(tmp_path, text):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    return p


GOOD_SCENE = """\
contact_model: elastic
duration: 1.0e-4
gravity: [0, 0, 0]
domain: {min: [-0.01, -0.01, -0.01], max: [0.01, 0.01, 0.01]}
materials:
  steel: {youngs_modulus: 2.0e11, poisson_ratio: 0.3, density: 7800, FRICTION_KEY: 0.3}
particles:
  - {position: [0, 0, 0], radius: 0.001, material: steel}
"""


@pytest.mark.parametrize("command", ["run", "validate"])
def test_unknown_key_did_you_mean(command, tmp_path):
    scene = _bad_scene(tmp_path, GOOD_SCENE.replace("FRICTION_KEY", "fricton"))
    res = epdem(command, scene, cwd=tmp_path)
    assert_one_line_error(res, "materials.steel", "fricton", "did you mean 'friction'")
    assert not list(tmp_path.glob("*.rrd"))


def test_unknown_key_via_set(tmp_path):
    res = epdem("run", REPO / "scenes" / "impact-wall.yaml", "--set", "materials.aluminium.fricton=0.3",
                "--steps", 10, cwd=tmp_path)
    assert_one_line_error(res, "fricton", "did you mean 'friction'")


def test_bad_value_via_set(tmp_path):
    res = epdem("run", REPO / "scenes" / "impact-wall.yaml", "--set", "materials.aluminium.poisson_ratio=0.6",
                "--steps", 10, cwd=tmp_path)
    assert_one_line_error(res, "materials.aluminium.poisson_ratio", "0.5")
    res = epdem("run", REPO / "scenes" / "impact-wall.yaml", "--set", "contact_model=hertz", cwd=tmp_path)
    assert_one_line_error(res, "contact_model")
    res = epdem("run", REPO / "scenes" / "impact-wall.yaml", "--set", "particles.7.radius=1", cwd=tmp_path)
    assert_one_line_error(res, "particles")


def test_missing_scene_file(tmp_path):
    res = epdem("run", tmp_path / "nope.yaml", cwd=tmp_path)
    assert_one_line_error(res, "nope.yaml", "not found")


def test_set_override_takes_effect(tmp_path):
    summ = tmp_path / "s.json"
    epdem("run", REPO / "scenes" / "impact-wall.yaml", "--steps", 200, "--no-record", "--summary", summ,
          "--set", "contact_model=hertz-mindlin", "--set", "materials.aluminium.restitution=0.5",
          cwd=tmp_path, check=0)
    s = json.loads(summ.read_text())
    assert s["contact_model"] == "hertz-mindlin"
    assert "recording" not in s
    # without the restitution the model is rejected: the override really reached the validator
    res = epdem("run", REPO / "scenes" / "impact-wall.yaml", "--steps", 10, "--no-record",
                "--set", "contact_model=hertz-mindlin", cwd=tmp_path)
    assert_one_line_error(res, "restitution")


ONE_SPHERE = """\
contact_model: hertz-mindlin
duration: 1.0
gravity: [0, 0, 0]
domain: {min: [-0.01, -0.01, -0.01], max: [0.01, 0.01, 0.01]}
materials:
  m: {youngs_modulus: 1.0e7, poisson_ratio: 0.3, density: 2500, friction: 0.5, restitution: 0.9}
particles:
  - {position: [0, 0, 0], radius: 0.0015, material: m}
"""


@pytest.mark.parametrize("precision, steps, dt", [("f64", 80000, 1e-5), ("f32", 80000, 1e-5), ("f32", 2000, 3e-6)])
def test_steps_runs_exactly_that_many_steps(precision, steps, dt, tmp_path):
    """--steps N runs N steps, counted, whatever the clock says. The clock is a sum of steps in the
    run's precision: in f64, after 80,000 steps of 1e-5 s it lies ~4e-12 s short of 0.8 s; in f32
    it drifts by whole steps, ahead by 71 steps of 1e-5 s after 80,000 and behind by one step of
    3e-6 s after 2,000, so a run ended by its clock stopped at 79,929 and 2,001 steps."""
    scene = tmp_path / "one.yaml"
    scene.write_text(ONE_SPHERE)
    summ = tmp_path / "s.json"
    epdem("run", scene, "--steps", steps, "--dt", dt, "--precision", precision, "--no-record", "--no-ledger",
          "--summary", summ, cwd=tmp_path, check=0)
    s = json.loads(summ.read_text())
    assert s["steps"] == steps and s["status"] == "completed"
    if precision == "f64":
        assert s["simulated_time"] == pytest.approx(steps * dt, abs=1e-9)


# ------------------------------------------------------------------ validate
def test_validate_ok(tmp_path):
    res = epdem("validate", REPO / "scenes" / "chute.yaml", cwd=tmp_path, check=0)
    assert "ok" in res.stdout and "1000 particles" in res.stdout
    res = epdem("validate", REPO / "scenes" / "impact-wall.yaml", "--set", "contact_model=elastic",
                cwd=tmp_path, check=0)
    assert "model elastic" in res.stdout
    assert not list(tmp_path.iterdir()), "validate must not write files"


def test_validate_errors(tmp_path):
    res = epdem("validate", REPO / "scenes" / "impact-wall.yaml", "--set", "duration=-1", cwd=tmp_path)
    assert_one_line_error(res, "duration")
    scene = _bad_scene(tmp_path, "contact_model: elastic\nduration: [1\n")
    res = epdem("validate", scene, cwd=tmp_path)
    assert_one_line_error(res, "bad.yaml")


# --------------------------------------------------------------- interruption
def _start(args, cwd):
    proc = subprocess.Popen([sys.executable, "-m", "epdem.cli", *map(str, args)], cwd=cwd, env=cli_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            # a background shell may start us with SIGINT ignored: restore the default
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    lines: queue.Queue = queue.Queue()

    def pump():
        for line in proc.stdout:
            lines.put(line)
        lines.put(None)

    threading.Thread(target=pump, daemon=True).start()
    return proc, lines


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_interrupt_leaves_valid_recording_and_state(signum, tmp_path):
    """An interrupted run keeps a valid recording and writes its state: to --state (SIGINT case),
    or, when none was asked for, to <scene>.state.npz (SIGTERM case)."""
    with_state = signum == signal.SIGINT
    rrd = tmp_path / "hopper.rrd"
    state = tmp_path / ("hopper.npz" if with_state else "hopper.state.npz")
    proc, lines = _start(["run", REPO / "scenes" / "hopper.yaml", "--steps", 100000, "--rrd", rrd]
                         + (["--state", state] if with_state else []), tmp_path)
    out = []
    try:
        deadline = time.monotonic() + 180
        while True:  # the first progress line ("[stage] t=...") comes after the first steps
            try:
                line = lines.get(timeout=max(0.1, deadline - time.monotonic()))
            except queue.Empty:
                pytest.fail("no progress line within 180 s:\n" + "".join(out))
            if line is None:
                pytest.fail(f"epdem exited early ({proc.wait()}):\n" + "".join(out) + proc.stderr.read())
            out.append(line)
            if line.startswith("["):
                if "Taichi" not in line:
                    break
        time.sleep(1.0)
        assert proc.poll() is None, "the run finished before it could be interrupted"
        proc.send_signal(signum)
        rc = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    while (line := lines.get(timeout=10)) is not None:
        out.append(line)
    stdout, stderr = "".join(out), proc.stderr.read()
    assert rc in (130, 143), f"exit {rc}\n{stdout}\n{stderr}"
    if signum == signal.SIGTERM:
        assert rc == 143
    assert "Traceback" not in stderr, stderr
    assert "interrupted:" in stdout, stdout
    check_recording(rrd)
    st = check_state(state)
    assert int(st["step"]) > 0 and len(st["id"]) > 0


# ------------------------------------------------------------ time step guard
def test_absurd_dt_fails_cleanly_before_any_output(tmp_path):
    """An explicit dt far above the stability bound is bad input: refused in one line before any
    output is opened, so what an earlier run wrote under the same names is left as it was (it was
    overwritten by an empty recording and the state at t = 0, found in review)."""
    outputs = rrd, state, summ = tmp_path / "x.rrd", tmp_path / "x.npz", tmp_path / "x.json"
    for path in outputs:
        path.write_bytes(b"an earlier run")
    res = epdem("run", REPO / "scenes" / "impact-wall.yaml", "--dt", "1e-3", "--steps", 300, "--rrd", rrd,
                "--state", state, "--summary", summ, cwd=tmp_path)
    assert_one_line_error(res, "dt = 1.000e-03 s", "stability bound", "drop --dt")
    assert all(path.read_bytes() == b"an earlier run" for path in outputs)


@pytest.mark.skipif(Path("/dev/nvidia0").exists() or Path("/dev/nvidiactl").exists(),
                    reason="this machine has a CUDA device")
def test_a_gpu_backend_that_is_not_there_is_refused_in_one_line(tmp_path):
    """--arch cuda without a CUDA device: Taichi warns on stderr and falls back to the CPU; epdem
    refuses the run in one line (Taichi's warnings held back) and writes nothing."""
    state = tmp_path / "x.npz"
    res = epdem("run", REPO / "scenes" / "head-on.yaml", "--arch", "cuda", "--no-record", "--state", state,
                cwd=tmp_path)
    assert_one_line_error(res, "--arch cuda", "could not start the cuda backend", "--arch cpu")
    assert not state.exists()


# ------------------------------------------------------------ kernel cache
def test_a_lock_file_left_in_the_kernel_cache_is_removed(tmp_path, monkeypatch):
    """Taichi's cache lock left by a process killed while it held it: the next run removes it, so
    its error stays one line (Taichi warns on stderr at its first compile and at exit while the
    file is there) and the cache is written again."""
    cache = tmp_path / "ticache"
    cache.mkdir()
    (cache / "ticache.lock").touch()
    monkeypatch.setenv("EPDEM_TAICHI_CACHE", str(cache))
    res = epdem("run", REPO / "scenes" / "impact-wall.yaml", "--dt", "1e-3", "--steps", 10, "--no-record",
                cwd=tmp_path)
    assert_one_line_error(res, "stability bound")
    assert not (cache / "ticache.lock").exists() and (cache / "ticache.tcb").exists()


@pytest.mark.parametrize("option, value, needle", [
    ("--threads", "0", "--threads: must be a whole number"),
    ("--dt", "0", "--dt: must be a time step > 0"),
    ("--steps", "0", "--steps: must be a whole number"),
    ("--duration", "-1", "--duration: must be a time > 0"),
    ("--state", "afile/x.npz", "afile is a file, not a folder"),
    ("--summary", "afile/s.json", "afile is a file, not a folder"),
])
def test_bad_run_options_fail_before_the_run(option, value, needle, tmp_path):
    """Options that would crash (--threads 0: SIGFPE in Taichi), run backwards or forever (--dt < 0),
    silently run the whole scene (--steps 0) or lose the result at the end (an unwritable --state or
    --summary, a traceback after the run) are refused in one line before anything runs."""
    (tmp_path / "afile").write_text("")
    res = epdem("run", REPO / "scenes" / "head-on.yaml", option, value, "--no-record", cwd=tmp_path)
    assert_one_line_error(res, needle)


def test_blowup_keeps_the_last_good_checkpoint(tmp_path, monkeypatch):
    """A run that blows up does not write the blown-up state over the last good checkpoint (it did:
    the --state file, which is also the checkpoint, then held the state at |v| = 1000 m/s, found in
    review); the summary says where the last good state is."""
    from types import SimpleNamespace

    from epdem import runner
    from epdem.errors import BlowUpError
    from epdem.scene import load_scene

    advance, good = runner.Simulation.advance, {}

    def blows_up_at_the_fourth_call(self, n_steps):
        if len(good) == 3:
            raise BlowUpError("the simulation blew up (a test)")
        obs = advance(self, n_steps)
        good[len(good)] = (self.steps, self.time)
        return obs

    monkeypatch.setattr(runner.Simulation, "advance", blows_up_at_the_fourth_call)
    state = tmp_path / "s.npz"
    args = SimpleNamespace(arch="cpu", precision=None, threads=None, dt=None, no_ledger=False, resume=None,
                           duration=None, steps=2000, no_record=True, rrd=None, state=str(state), summary=None,
                           checkpoint_every=1e-9, dump=None, dump_every=None)
    summary = runner.run_scene(load_scene(REPO / "scenes" / "impact-wall.yaml"), args, log=lambda *a: None)
    assert summary["status"] == "failed" and "blew up" in summary["error"] and "state" not in summary
    steps, t = good[2]
    assert int(np.load(state)["step"]) == steps
    assert summary["state_note"] == f"state not written (blown up); the last good one is {state} at t = {t:.6g} s"


def test_blowup_guard_in_advance():
    """The energy check in Simulation.advance (in-process: a genuine blow-up below the 10× dt refusal
    is hard to provoke, so the available-energy bound is shrunk instead)."""
    from epdem.errors import UserError
    from epdem.runner import Simulation
    from epdem.scene import load_scene

    sim = Simulation(load_scene(REPO / "scenes" / "impact-wall.yaml"), log=lambda *a: None)
    assert sim.energy_ref > 0.5 * 1.41e-3 * 2.0**2 * 0.9  # at least the initial kinetic energy
    sim.advance(5)                                         # a normal step passes
    sim.energy_ref = 1e-12
    with pytest.raises(UserError, match=r"blew up .* dt = "):
        sim.advance(5)


def test_blowup_that_throws_particles_out_is_caught():
    """A blow-up that throws particles out of the domain leaves little kinetic energy inside, and such
    a run ended 'completed' (review): the check counts what the removed particles carried out."""
    from epdem.errors import BlowUpError
    from epdem.runner import Simulation
    from epdem.scene import load_scene

    sim = Simulation(load_scene(REPO / "scenes" / "head-on.yaml"), log=lambda *a: None)
    v = sim.engine.v.to_numpy()
    v[0] = [0.0, 0.0, 1e4]  # 7e4 J, against ~1e-3 J available: what only a blown-up step could give
    sim.engine.v.from_numpy(v)
    with pytest.raises(BlowUpError, match=r"J of it carried out of the domain"):
        sim.advance(200)
    assert sim.observe()["removed"] == 1


# -------------------------------------------------------------- epdem contact
def _history_csv(path, n=30):
    up = np.linspace(0.0, 2e-5, n)
    ov = np.concatenate([up, up[::-1]])
    tg = np.concatenate([np.linspace(0.0, 1e-6, n), np.linspace(1e-6, 0.0, n)])
    with open(path, "w") as fh:
        fh.write("overlap,tangential\n")
        for a, b in zip(ov, tg):
            fh.write(f"{a:.8g},{b:.8g}\n")
    return 2 * n


def test_contact_displacement_csv_and_rrd(tmp_path):
    n = _history_csv(tmp_path / "h.csv")
    res = epdem("contact", "--model", "elastoplastic", "--material", "aluminium-paper", "--history", "h.csv",
                "--out", "out.csv", "--rrd", "c.rrd", cwd=tmp_path, check=0)
    assert "wrote out.csv" in res.stdout
    with open(tmp_path / "out.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == CONTACT_COLUMNS
    assert len(rows) == n + 1
    data = np.array([[float(v) for v in r] for r in rows[1:]])
    assert np.all(np.isfinite(data))
    col = {c: data[:, i] for i, c in enumerate(CONTACT_COLUMNS)}
    assert col["normal_force"].max() > 100.0          # ~800 N at 20 µm for the paper's spheres
    assert np.all(col["normal_force"] >= 0)
    assert col["p_max"].max() == pytest.approx(col["normal_force"].max())  # reset once separated
    assert col["delta_p"].max() > 0                    # 20 µm is well past yield: a plastic offset
    assert np.all(np.abs(col["tangential_force"]) <= 0.2 * col["normal_force"] + 1e-9)  # |Q| ≤ μ P
    entities = verify_rrd(tmp_path / "c.rrd")
    assert any(e.startswith("/contacts/0") for e in entities), entities


def test_contact_material_file_reads_numbers_like_a_scene(tmp_path):
    """`youngs_modulus: 70.0e9` is a number in a material file as in a scene (one YAML loader)."""
    (tmp_path / "m.yaml").write_text("youngs_modulus: 70.0e9\npoisson_ratio: 0.3\nyield_stress: 1.0e8\n"
                                     "friction: 0.2\nradius: 5.0e-3\ndensity: 2.7e3\n")
    (tmp_path / "h.csv").write_text("overlap,tangential\n1e-7,0\n2e-7,1e-8\n")
    res = epdem("contact", "--model", "elastic", "--material", "m.yaml", "--history", "h.csv", "--out", "o.csv",
                cwd=tmp_path, check=0)
    assert "wrote o.csv" in res.stdout
    (tmp_path / "dup.yaml").write_text("youngs_modulus: 7e10\nyoungs_modulus: 7e10\n")
    res = epdem("contact", "--model", "elastic", "--material", "dup.yaml", "--history", "h.csv", "--out", "o.csv",
                cwd=tmp_path)
    assert_one_line_error(res, "dup.yaml", "duplicate key")


def test_contact_bad_csv(tmp_path):
    (tmp_path / "missing.csv").write_text("overlap,foo\n1e-6,0\n")
    res = epdem("contact", "--model", "elastic", "--material", "aluminium-paper", "--history", "missing.csv",
                "--out", "o.csv", cwd=tmp_path)
    assert_one_line_error(res, "missing.csv", "tangential")
    (tmp_path / "text.csv").write_text("overlap,tangential\n1e-6,0\n2e-6,abc\n")
    res = epdem("contact", "--model", "elastic", "--material", "aluminium-paper", "--history", "text.csv",
                "--out", "o.csv", cwd=tmp_path)
    assert_one_line_error(res, "text.csv", "line 3", "tangential")
    res = epdem("contact", "--model", "elastic", "--material", "aluminium-paper", "--history", "absent.csv",
                "--out", "o.csv", cwd=tmp_path)
    assert_one_line_error(res, "absent.csv")
    assert not (tmp_path / "o.csv").exists()


def test_contact_paper_history(tmp_path):
    res = epdem("contact", "--paper-history", "A", "--rrd", "loops.rrd", cwd=tmp_path, check=0)
    entities = verify_rrd(tmp_path / "loops.rrd")   # one tracked contact per model
    assert {e.split("/")[2] for e in entities if e.startswith("/contacts/")} == {"0", "1"}, entities
    header = next(ln for ln in res.stdout.splitlines() if ln.startswith("hist"))
    assert "beta" in header.split()
    rows = [ln.split() for ln in res.stdout.splitlines() if ln.startswith("A ")]
    assert {r[1] for r in rows} == {"elastic", "elastoplastic"}
    for r in rows:
        beta = float(r[4])
        assert 0 < beta <= 1


# ------------------------------------------------------- resume, checkpoints, dumps
def test_resume_matches_an_uninterrupted_run_and_dumps_and_checkpoints(tmp_path):
    """800 hopper steps in one run against 400 + 400 through --state / --resume (one thread each).
    The resumed run rebuilds its neighbour list at the resume, so forces are summed in another
    order: positions agree to round-off grown over 400 steps of a falling, colliding fill
    (1e-12 m against 1.5 mm beads), contacts and the energy ledger to the same degree."""
    hopper = REPO / "scenes" / "hopper.yaml"
    common = ["--threads", 1, "--no-record"]
    a, b, c = tmp_path / "a.npz", tmp_path / "b.npz", tmp_path / "c.npz"
    sa, sc = tmp_path / "a.json", tmp_path / "c.json"
    epdem("run", hopper, "--steps", 800, "--state", a, "--summary", sa, *common, cwd=tmp_path, check=0)
    dt = json.loads(sa.read_text())["dt"]
    ckpt = tmp_path / "ckpt.npz"
    res = epdem("run", hopper, "--steps", 400, "--state", b, "--dump", tmp_path / "dumps", "--dump-every", 100 * dt,
                *common, cwd=tmp_path, check=0)
    epdem("run", hopper, "--steps", 400, "--checkpoint-every", 150 * dt, "--state", ckpt, *common,
          cwd=tmp_path, check=0)
    res = epdem("run", hopper, "--resume", b, "--steps", 400, "--state", c, "--summary", sc, *common,
                cwd=tmp_path, check=0)
    assert "resumed" in res.stdout
    sta, stc = check_state(a), check_state(c)
    assert int(stc["step"]) == int(sta["step"]) == 800
    np.testing.assert_array_equal(stc["id"], sta["id"])
    np.testing.assert_allclose(stc["position"], sta["position"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(stc["velocity"], sta["velocity"], rtol=0, atol=1e-9)
    assert stc["engine.contact_owner"].size == sta["engine.contact_owner"].size
    ea, ec = json.loads(sa.read_text())["energy"], json.loads(sc.read_text())["energy"]
    assert ec["dissipated_normal"] == pytest.approx(ea["dissipated_normal"], rel=1e-6)
    # dumps at 0, 100, 200, 300, 400 steps
    dumps = sorted((tmp_path / "dumps").glob("dump_*.npz"))
    assert len(dumps) == 5
    with np.load(dumps[-1]) as d:
        assert int(d["step"]) == 400 and d["position"].shape == (d["id"].size, 3)
        np.testing.assert_array_equal(d["position"], check_state(b)["position"])
    # a checkpoint is a resumable state, written at a check point after each interval
    assert int(check_state(ckpt)["step"]) == 400
    # a state of another scene is refused in one line
    res = epdem("run", REPO / "scenes" / "impact-wall.yaml", "--resume", b, "--steps", 10, "--no-record", cwd=tmp_path)
    assert_one_line_error(res, "--resume", "scene")
