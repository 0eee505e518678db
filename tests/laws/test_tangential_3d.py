"""The 3-D tangential rule against the rigid-body Coulomb ODE (tests/mdr_reference.py).

A sphere (the aluminium of the restitution study, R = 5 mm) slides on a rigid plane under its
weight, with a sideways body force g_t ⟂ its initial slip, so that the slip direction turns all
the time. The contact law (ContactModel.evaluate, what the DEM calls) supplies the friction; the
sphere's translation and spin are integrated here (semi-implicit Euler, the overlap held at the
weight's Hertz overlap). Coulomb's law says the friction is anti-parallel to the slip at every
instant, which the rigid-body ODE integrates exactly (scipy, rtol 1e-10).
"""
import dataclasses
import math

import numpy as np
import pytest

import mdr_reference as ref
import tangential_support
from epdem import materials as M
from tangential_support import DELTA_N, MASS, MU, R, planar_path_driver, polyline, slip_scale, vector_bed_path

G_N = 9.81
ALU = dataclasses.replace(tangential_support.ALU, restitution=0.9)  # hertz-mindlin's damping needs e
GYRATION = 0.4
U0 = (1.2, 0.0)           # initial contact-point slip [m/s]
G_T = (0.0, 0.5 * MU * G_N)  # sideways body force per mass [m/s²]
T_END, DT = 0.1, 2e-6


@pytest.fixture(scope="module")
def slide():
    from epdem.kernels import runtime
    runtime.init()
    import taichi as ti

    from epdem.kernels.contact_model import ContactModel, ModelConfig
    from epdem.kernels.pair_table import make_contact_params, pair_struct

    built = {}

    def build(name):
        model = ContactModel(ModelConfig.for_model(name))
        vec3 = model.vec3
        pair = pair_struct().field(shape=())
        params_of = make_contact_params(model)
        steps = int(round(T_END / DT))
        out = ti.field(ti.f64, (steps, 8))

        @ti.kernel
        def run(delta: ti.f64):
            prm = params_of(pair[None], R, MASS)
            n = vec3(0.0, 0.0, 1.0)
            g_t = vec3(G_T[0], G_T[1], 0.0)
            ti.loop_config(serialize=True)
            for _ in range(1):
                st = model.State()
                model.fresh_state(st, prm)
                u = vec3(U0[0], U0[1], 0.0)
                v = u
                x = vec3(0.0)
                for k in range(steps):
                    o = model.evaluate(st, prm, delta, 0.0, n, u * DT, u)
                    f = -o.ft  # the force on the sphere
                    v += (g_t + f / MASS) * DT
                    u += (g_t + f * (1.0 + 1.0 / GYRATION) / MASS) * DT
                    x += v * DT
                    out[k, 0], out[k, 1] = x[0], x[1]
                    out[k, 2], out[k, 3] = u[0], u[1]
                    out[k, 4], out[k, 5] = o.ft[0], o.ft[1]
                    out[k, 6] = o.p_contact

        def go():
            pair[None] = M.pair_constants(name, ALU, None)  # noqa: the struct takes the dict's fields
            delta = (MASS * G_N / (4.0 / 3.0 * M.effective_modulus(ALU, None) * math.sqrt(R))) ** (2.0 / 3.0)
            run(delta)
            return out.to_numpy()

        return go

    def get(name):
        if name not in built:
            built[name] = build(name)
        return built[name]()

    return get


def trajectory_error(h):
    """(|x − x_Coulomb|/|x_Coulomb| at T_END, the slip direction's error there [°], the largest
    angle between Q and the slip once the contact has slid 5 μP/K_T0 [°])."""
    g_n = h[0, 6] / MASS
    t, x_ref, _v, u_ref = ref.coulomb_slider(g_n, G_T, MU, GYRATION, U0, U0, T_END, n_out=11)
    x = h[-1, 0:2]
    u = h[-1, 2:4]
    err_x = float(np.linalg.norm(x - x_ref[-1]) / np.linalg.norm(x_ref[-1]))
    err_u = math.degrees(math.atan2(u[1], u[0]) - math.atan2(u_ref[-1, 1], u_ref[-1, 0]))
    cosang = (h[:, 2] * h[:, 4] + h[:, 3] * h[:, 5]) / (np.hypot(h[:, 2], h[:, 3]) * np.hypot(h[:, 4], h[:, 5]))
    k0 = 8.0 * M.effective_shear(ALU, None) * math.sqrt(R * (h[0, 6] / (4.0 / 3.0 * M.effective_modulus(ALU, None)
                                                                     * math.sqrt(R))) ** (2.0 / 3.0))
    slid = np.cumsum(np.hypot(h[:, 2], h[:, 3])) * DT
    late = (slid > 5.0 * MU * h[0, 6] / k0) & (np.hypot(h[:, 4], h[:, 5]) > 0.0)
    return err_x, abs(err_u), float(np.degrees(np.arccos(np.clip(cosang[late], -1.0, 1.0))).max())


@pytest.fixture(scope="module")
def planar_path():
    """path(model, δ_n, Δξ) -> Q at a constant overlap δ_n (tests/tangential_support.py)."""
    return planar_path_driver(ALU)


def test_closed_sub_slip_loops_create_no_energy(planar_path):
    """Random closed 2-D loops of δ_t at constant P below gross slip: the work done on the contact
    ∮Q·dδ (trapezoidal, exact for a linear spring) is ≥ −1e-9 ∮|Q·dδ|."""
    scale, _p = slip_scale()
    rng = np.random.default_rng(11)
    worst = math.inf
    for _ in range(8):
        pts = rng.uniform(-0.6, 0.6, (6, 2)) * scale
        pts = np.vstack([[0.0, 0.0], pts, [[0.0, 0.0]]])
        path = polyline(pts, 40)
        dxi = np.diff(path, axis=0)
        q = planar_path("elastic", DELTA_N, np.vstack([dxi, dxi]))  # two laps of the same loop
        q_prev = np.vstack([[0.0, 0.0], q[:-1]])
        dw = 0.5 * np.einsum("ij,ij->i", q + q_prev, np.vstack([dxi, dxi]))
        work = dw[dxi.shape[0]:].sum()  # the second lap: a closed loop from a loaded state
        worst = min(worst, work / np.abs(dw[dxi.shape[0]:]).sum())
    print(f"\nclosed sub-slip loops: min ∮Q·dδ / ∮|Q·dδ| = {worst:.3e}")
    assert worst >= -1e-9


def test_collinear_motion_is_the_1d_law(planar_path, single_contact_driver):
    """A path along one line at 30° to x gives, along that line, the single-contact driver's Q."""
    scale, _p = slip_scale()
    s = scale * np.concatenate([np.linspace(0, 1.2, 60), np.linspace(1.2, -0.7, 90), np.linspace(-0.7, 0.4, 50)])
    e = np.array([math.cos(0.5236), math.sin(0.5236)])
    q = planar_path("elastic", DELTA_N, np.diff(np.concatenate([[0.0], s]))[:, None] * e)
    sc = single_contact_driver("elastic")
    sc.set_pair(M.pair_constants("elastic", ALU, None), R, MASS)
    out_f = np.zeros((s.size + 1, 7))
    sc.displacement_driven(np.full(s.size + 1, DELTA_N), np.concatenate([[0.0], s]), out_f,
                           np.zeros((s.size + 1, 2), np.int32))
    np.testing.assert_allclose(q @ e, out_f[1:, 1], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(q @ np.array([-e[1], e[0]]), 0.0, atol=1e-12 * np.abs(q).max())


def test_reversal_with_a_sideways_drift_keeps_the_unloading(planar_path):
    """Out along x by 0.8 μP/K_T0, then back to −0.8 while y drifts by 0.2: the unloading through
    q = 0 stays Mindlin–Deresiewicz along the line (no re-anchoring on a small Q_⊥) and follows the
    vector spring bed within 0.05 μP (measured 0.039; re-anchoring when |Q_⊥| > |q|: 0.121)."""
    scale, p = slip_scale()
    pts = np.array([(0.0, 0.0), (0.8, 0.0), (-0.8, 0.2)]) * scale
    path = polyline(pts, 300)
    q = planar_path("elastic", DELTA_N, np.diff(path, axis=0))
    assert np.abs(q - vector_bed_path(path)).max() < 0.05 * MU * p


@pytest.mark.parametrize("model", ["hertz-mindlin", "elastic", "elastoplastic"])
def test_turning_slip_follows_the_rigid_body_coulomb_ode(slide, model):
    err_x, err_u, worst_angle = trajectory_error(slide(model))
    print(f"\n{model}: trajectory {err_x:.2e}, slip direction {err_u:.2f}°, Q against slip ≤ {worst_angle:.2f}°")
    assert err_x < 0.005 and err_u < 1.0 and worst_angle < 1.0
