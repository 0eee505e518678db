"""The same scenes on the CPU and on Vulkan (where a Vulkan device exists: Mesa's lavapipe runs
Taichi's Vulkan backend on the CPU): the shipped validation scenes head-on, impact-wall and
oblique-impact, and 300 steps of a small hopper (analytic and mesh walls), in f32 and in f64 where the device runs it (the
f64 cases skip with the refusal's reason on a device without Vulkan's shaderFloat64).
Each backend runs in a subprocess of its own (Taichi holds one runtime per process); the four
runs start together when the module starts. Vulkan runs the GPU's design, each pair's force on its
partner added atomically with no inbox (epdem.kernels.backend, partner_atomics), so the comparison
checks it against the CPU's inbox too.

Two-body scenes: the same number of contacts at every recorded step, the contact's first and
last step within one step, and restitution, velocities and positions within a bound derived
from round-off:

* Vulkan's precision rules for 32-bit floats (the Vulkan specification, "Precision and Operation
  of SPIR-V Instructions"): add, subtract and multiply are correctly rounded (relative error
  ≤ u = 2^-24); division within 2.5 ULP (5u); sqrt is inherited from 1/inversesqrt, which is
  within 2 ULP: 4u + 5u = 9u; fma is inherited from a multiply and an add (2u). pow is within
  an error growing with its arguments, but the laws never call it: their cube roots are
  kernels/fastmath.cbrt_pos, multiplies and adds only (within 4 ulp on either backend). For
  f64 the specification promises only the precision of f32, so the f64 bound is the f32 one.
* The overlap δ = r_i + r_j − |x_i − x_j| takes the difference of two nearly equal lengths: |d|²
  costs 3 roundings (1.5u on |d|), the square root 9u on Vulkan, u on the CPU, so the two
  backends' overlaps differ by |Δδ| ≤ 13 u L at equal positions, L = r_i + r_j (a pair) or the
  sphere's radius (a wall, whose gap is a dot product: a few u R).
* The normal force grows as δ^{3/2} (Hertz; the plastic branch grows more slowly), so
  |ΔP|/P ≤ (3/2)|Δδ|/δ, and the impulse J = ∫P dt differs by |ΔJ|/J ≤ (3/2)|Δδ|⟨1/δ⟩_P, where
  the force-weighted mean of 1/δ over a half-sine overlap history is
  ∫sin^{1/2}/∫sin^{3/2} / δ_max = 1.37/δ_max. The tangential force is bounded by μP and follows
  P. The laws' own chain of some twenty operations adds at most 20 × 5u = 100u.
* So every velocity component after the impact agrees within
  tol_v = u (1.5 · 1.37 · 13 L/δ_max + 100) · v_impact ≈ u (27 L/δ_max + 100) v_impact
  (δ_max from the CPU run); restitution within tol_v / v_impact; spins within
  (5/2) tol_v / R (a sphere's tangential impulse J_t changes ω by (5/2) J_t/(m R)); positions
  within tol_v · T (the velocity difference over the run's duration T) plus the drift's own
  rounding, N steps × 2u |x|_max.

For head-on L/δ_max ≈ 580, so tol_v ≈ 1.6e4 u ≈ 9e-4 of the impact speed: the worst case the
specification allows. lavapipe rounds sqrt and division correctly, and the two backends agree
far closer (docs/engine.md, "Backends", has the measured differences); the bound is what any
conformant device must meet.

Hopper (150 beads thrown onto the closed gate at 3 m/s, 300 steps; the main-job hopper, and the
same with its cone and bin as a triangle mesh, scenes/hopper-mesh.yaml): contact count within 0.5 % and kinetic
energy within 1 % at every 25th step (a granular flow amplifies round-off, so it is compared in
its sums, not particle by particle), and the same number of contacts followed by the scene's
``track_contacts: {first_yielding: 3}`` (the claim of a tracking slot is an integer atomic, which
lavapipe miscompiles inside the contact loop: epdem.kernels.backend)."""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
U = 2.0 ** -24  # the unit round-off of f32
TWO_BODY = ("head-on", "impact-wall", "oblique-impact")
# 150 beads thrown at 3 m/s onto the closed gate: the bed compacts from the bottom up
HOPPER_OVERRIDES = ["particles.0.count=150", "particles.0.region.radius=0.008", "particles.0.region.length=0.03",
                    "particles.0.region.point=[0,0,0]", "particles.0.velocity=[0,0,-3]", "max_speed=3"]
HOPPER_STEPS, HOPPER_EVERY = 300, 25
HOPPERS = ("hopper", "hopper-mesh")  # the cone and bin analytic, and as a triangle mesh

# through epdem's own initialisation, with its kernel cache (a Taichi process with Taichi's default
# settings evicts kernels from the cache it finds at exit: epdem.kernels.runtime.cache_folder)
VULKAN_PROBE = "from epdem.kernels import runtime; runtime.init(arch='vulkan', precision='f32'); print(True)"


def _vulkan_available() -> bool:
    """Whether Taichi starts its Vulkan backend here (it falls back to the CPU without a device)."""
    try:
        out = subprocess.run([sys.executable, "-c", VULKAN_PROBE], capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        return False
    return out.returncode == 0 and out.stdout.strip().endswith("True")


pytestmark = [pytest.mark.slow, pytest.mark.skipif(not _vulkan_available(), reason=(
    "no Vulkan device for Taichi (apt-get install -y mesa-vulkan-drivers gives lavapipe)"))]


# ---------------------------------------------------------------- the runs (in a subprocess)
def _two_body_run(scene_name, arch, precision):
    """The scene in one step() call (a host round trip per step costs more than the step on
    lavapipe), its one possible contact tracked: the tracked samples say at which steps it touched."""
    from epdem.runner import Simulation
    from epdem.scene import load_scene

    partner = 1 if scene_name == "head-on" else "floor"
    scene = load_scene(ROOT / "scenes" / f"{scene_name}.yaml", [f"record.track_contacts={{pairs: [[0, {partner}]]}}"])
    sim = Simulation(scene, arch=arch, precision=precision, log=lambda *a: None)
    eng = sim.engine
    steps = int(round(scene.duration / sim.plan.dt))
    obs = sim.advance(steps)
    (samples,) = eng.drain_tracked()  # rows (step, overlap, P, ...) of the steps in contact
    contacts = np.zeros(steps, int)
    contacts[samples[:, 0].astype(int) - 1] = 1
    x0, v0 = scene.particles.position[sim.order], scene.particles.velocity[sim.order]
    return dict(dt=sim.plan.dt, steps=steps, record_every=scene.record.every, contacts=contacts.tolist(),
                max_overlap_ratio=float(np.max(samples[:, 1], initial=0.0) / eng.r.to_numpy().min()),
                observed_overlap_ratio=float(obs["max_overlap_ratio"]), radius=eng.r.to_numpy().astype(float).tolist(),
                x0=np.asarray(x0, float).tolist(), v0=np.asarray(v0, float).tolist(),
                x=eng.x.to_numpy().astype(float).tolist(), v=eng.v.to_numpy().astype(float).tolist(),
                w=eng.w.to_numpy().astype(float).tolist())


def _hopper_run(arch, precision, scene_name):
    from epdem.runner import Simulation
    from epdem.scene import load_scene

    scene = load_scene(ROOT / "scenes" / f"{scene_name}.yaml", HOPPER_OVERRIDES)
    sim = Simulation(scene, arch=arch, precision=precision, log=lambda *a: None)
    samples = []
    for _ in range(HOPPER_STEPS // HOPPER_EVERY):
        obs = sim.advance(HOPPER_EVERY)
        samples.append(dict(contacts=int(obs["contacts"]) + int(sim.engine.wtouch.to_numpy().sum()),
                            kinetic=float(obs["kinetic_translational"] + obs["kinetic_rotational"]),
                            tracked=min(int(sim.engine.track_count[None]), sim.engine.tracked)))
    return samples


def _backend_main(arch, precision, out):
    from epdem.kernels import runtime

    try:
        runtime.init(arch=arch, precision=precision)
    except ValueError as exc:  # this device has no f64
        Path(out).write_text(json.dumps({"refused": str(exc)}))
        return
    result = {name: _two_body_run(name, arch, precision) for name in TWO_BODY}
    for name in HOPPERS:
        result[name] = _hopper_run(arch, precision, name)
    Path(out).write_text(json.dumps(result))


# ---------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """{(arch, precision): result}: the four runs start together (a Vulkan refusal of f64 comes back
    at once, and the CPU's f64 run is then not compared)."""
    folder = tmp_path_factory.mktemp("backends")
    jobs = {}
    for arch, precision in (("vulkan", "f64"), ("vulkan", "f32"), ("cpu", "f32"), ("cpu", "f64")):
        out = folder / f"{arch}-{precision}.json"
        jobs[(arch, precision)] = (out, subprocess.Popen(
            [sys.executable, os.path.abspath(__file__), "--backend", arch, precision, str(out)],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT))
    results = {}
    try:
        for key, (out, job) in jobs.items():
            log, _ = job.communicate(timeout=600)
            assert job.returncode == 0, log[-3000:]
            results[key] = json.loads(out.read_text())
    finally:
        for _out, job in jobs.values():
            if job.poll() is None:
                job.kill()
                job.communicate()
    return results


def pair_of_runs(runs, precision):
    vk = runs[("vulkan", precision)]
    if "refused" in vk:
        pytest.skip(vk["refused"])
    return runs[("cpu", precision)], vk


# ---------------------------------------------------------------- the bound
def velocity_bound(cpu, v_impact):
    """tol_v of the module docstring (m/s)."""
    r = np.asarray(cpu["radius"])
    length = r.sum() if len(r) == 2 else r[0]  # a pair: r_i + r_j; a wall: R
    delta_max = cpu["max_overlap_ratio"] * r.min()
    return U * (1.5 * 1.37 * 13.0 * length / delta_max + 100.0) * v_impact


def contact_span(contacts):
    touching = np.flatnonzero(np.asarray(contacts) > 0)
    return int(touching[0]), int(touching[-1])


@pytest.mark.parametrize("precision", ["f32", "f64"])
@pytest.mark.parametrize("scene", TWO_BODY)
def test_two_body_scene_agrees_with_the_cpu(runs, scene, precision):
    cpu_all, vk_all = pair_of_runs(runs, precision)
    cpu, vk = cpu_all[scene], vk_all[scene]
    assert vk["steps"] == cpu["steps"] and vk["dt"] == cpu["dt"]
    every = max(1, int(round(cpu["record_every"] / cpu["dt"])))
    recorded = np.arange(every - 1, cpu["steps"], every)
    assert np.array_equal(np.asarray(vk["contacts"])[recorded], np.asarray(cpu["contacts"])[recorded])
    assert max(cpu["contacts"]) > 0, "the scene has no contact: nothing is compared"
    (c0, c1), (v0, v1) = contact_span(cpu["contacts"]), contact_span(vk["contacts"])
    assert abs(v0 - c0) <= 1 and abs(v1 - c1) <= 1, f"contact steps {v0}..{v1} on Vulkan, {c0}..{c1} on the CPU"

    v_in = np.asarray(cpu["v0"])
    v_impact = float(np.max(np.linalg.norm(v_in, axis=1)))
    tol_v = velocity_bound(cpu, v_impact)
    cv, vv = np.asarray(cpu["v"]), np.asarray(vk["v"])
    assert np.max(np.abs(vv - cv)) <= tol_v
    # restitution: the normal speed after over before (the line of centres, or the wall's normal z)
    axis = 0 if scene == "head-on" else 2
    e_cpu = -(cv[0, axis] - cv[-1, axis]) / (v_in[0, axis] - v_in[-1, axis]) if scene == "head-on" \
        else -cv[0, axis] / v_in[0, axis]
    e_vk = -(vv[0, axis] - vv[-1, axis]) / (v_in[0, axis] - v_in[-1, axis]) if scene == "head-on" \
        else -vv[0, axis] / v_in[0, axis]
    assert abs(e_vk - e_cpu) <= tol_v / v_impact
    r = min(cpu["radius"])
    assert np.max(np.abs(np.asarray(vk["w"]) - np.asarray(cpu["w"]))) * r <= 2.5 * tol_v
    duration = cpu["steps"] * cpu["dt"]
    x_max = float(np.max(np.abs(cpu["x"])))
    tol_x = tol_v * duration + cpu["steps"] * 2.0 * U * x_max
    assert np.max(np.abs(np.asarray(vk["x"]) - np.asarray(cpu["x"]))) <= tol_x


@pytest.mark.parametrize("precision", ["f32", "f64"])
@pytest.mark.parametrize("hopper", HOPPERS)
def test_small_hopper_agrees_with_the_cpu_in_contacts_and_kinetic_energy(runs, hopper, precision):
    cpu_all, vk_all = pair_of_runs(runs, precision)
    cpu, vk = cpu_all[hopper], vk_all[hopper]
    assert cpu[-1]["contacts"] > 100, "the hopper has too few contacts for a 0.5 % comparison"
    for k, (c, v) in enumerate(zip(cpu, vk)):
        step = (k + 1) * HOPPER_EVERY
        assert abs(v["contacts"] - c["contacts"]) <= 0.005 * c["contacts"], f"step {step}: {v} vs {c}"
        assert math.isclose(v["kinetic"], c["kinetic"], rel_tol=0.01), f"step {step}: {v} vs {c}"
        assert v["tracked"] == c["tracked"], f"step {step}: {v} vs {c}"
    assert cpu[-1]["tracked"] == 3, "the scene's first three yielding contacts are not all tracked"


if __name__ == "__main__" and len(sys.argv) == 5 and sys.argv[1] == "--backend":
    _backend_main(*sys.argv[2:])
