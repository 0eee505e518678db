"""Tests of the DEM engine (epdem.kernels.dem.DEMEngine) and of the wall geometry (epdem.kernels.walls).

1. head-on elastic impacts (pair; sphere on a plane): restitution, contact time and maximum
   overlap against Hertz;
2. elasto-plastic impacts on a wall: e = 1 well below the yield speed, e < 1 above it and
   falling with speed, and the DEM against the quasi-static restitution of the same law driven
   by the single-contact kernels;
3. linear and angular momentum (spin included) of a colliding cluster without walls;
4. a pair in rigid rotation gets no tangential force, and a loaded one keeps |Q| (Q turns
   with the pair);
5. the contact history survives neighbour-list rebuilds (bit for bit);
6. contact-slot (and neighbour-slot) overflow is reported with the particle id;
7. wall geometry: make_gap distances and normals against hand-computed values;
8. an f32 run agrees with the same f64 run to f32 precision (the f32 run in a subprocess);
9. particles leaving the domain are removed and counted.

Engines. Compiling an engine costs seconds (more without Taichi's offline cache), so the module
builds three and shares them: an elastic one (3 glass spheres, a plane wall), an elasto-plastic one and a
Hertz–Mindlin one (40 beads each; the elasto-plastic one has a plane wall that the tests without
walls switch off). An engine's particle count, walls, dt and skin are fixed at construction and
``load()`` resets its state. Particles a test does not use are parked at rest, far from
everything and from each other ("spectators"): no force acts on them and they do not move.

Prescribed kinematics (tests 4, 5). A pair cannot stay pressed together on its own (the
contact force is repulsive, there is no cohesion, a rigid rotation would need a centripetal
force), so these tests drive it. A step is kick, drift, force evaluation, kick; before each
step the velocities are set to the prescribed ones minus the half-kick the step is about to
apply (−dt/2·F/m with the forces of the last evaluation, the ones the first kick uses) and the
positions to the prescribed configuration minus dt times those velocities. The drift then lands
exactly on the prescribed configuration, and the contact is evaluated there with exactly the
prescribed velocities (up to round-off).
"""

import contextlib
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from epdem import materials as M

# ----------------------------------------------------------------------------- materials
# Glass-like spheres for the elastic impacts.
GLASS = M.Material(youngs_modulus=70e9, poisson_ratio=0.3, friction=0.3, density=2500.0, restitution=0.9)
R_GLASS = 1.0e-3
# The hopper scene's beads (HDPE-like with a DEM-reduced E and σ_Y, scenes/hopper.yaml);
# restitution 0.5 is for hertz-mindlin's damping.
BEADS = M.Material(youngs_modulus=5.0e6, poisson_ratio=0.4, friction=0.4, density=950.0, restitution=0.5,
                   yield_stress=1.0e5)
R_BEAD = 1.5e-3


def sphere_mass(rho, r):
    return rho * 4.0 / 3.0 * math.pi * np.asarray(r, float) ** 3


def calibrated(mat, r_star):
    """mat with C_a, K_c from epdem.calibration.calibrate over 1.5–200 P_Y at R* (as epdem.runner):
    arbitrary values can make the virgin curve non-monotone."""
    from epdem.calibration import calibrate

    e_star = M.effective_modulus(mat, mat)
    p_y = M.yield_force(e_star, r_star, mat.yield_stress)
    cal = calibrate(e_star, r_star, mat.poisson_ratio, mat.yield_stress, 1.5 * p_y, 200.0 * p_y)
    return M.Material(**{**mat.__dict__, "ca_hat": cal.ca_hat, "kc_hat": cal.kc_hat})


def hertz_tc_coefficient():
    """The exact constant C of t_c = C (m*²/(R* E*² v))^{1/5}: C = 2 I (15/16)^{2/5} with
    I = ∫₀¹ (1 − x^{5/2})^{-1/2} dx = (2/5) B(2/5, 1/2), so C = 2.8683 (the 2.87 usually quoted rounds it)."""
    beta = math.gamma(0.4) * math.gamma(0.5) / math.gamma(0.9)
    return 2.0 * 0.4 * beta * (15.0 / 16.0) ** 0.4


def hertz_tc(m_star, r_star, e_star, v, c=2.87):
    """Hertz contact time t_c = c (m*²/(R* E*² v))^{1/5}, by default with the rounded c = 2.87."""
    return c * (m_star**2 / (r_star * e_star**2 * v)) ** 0.2


def hertz_delta_max(m_star, r_star, e_star, v):
    return (15.0 * m_star * v**2 / (16.0 * math.sqrt(r_star) * e_star)) ** 0.4


def hertz_force(e_star, r_star, delta):
    return 4.0 / 3.0 * e_star * math.sqrt(r_star) * delta**1.5


# ----------------------------------------------------------------------------- rigs
class Rig:
    """A DEMEngine with its material(s), plus host helpers."""

    def __init__(self, model, mat, *, n, r_max, dt, walls=(), wall_mat=None, friction=True,
                 gravity=(0.0, 0.0, 0.0), contact_slots=12, neighbour_slots=32, domain=0.02, skin_ratio=0.2,
                 serial=None, partner_atomics=None):
        from epdem.kernels import runtime
        from epdem.kernels.contact_model import ContactModel, ModelConfig
        from epdem.kernels.dem import DEMEngine

        self.model_name = model
        self.mat = mat
        self.cm = ContactModel(ModelConfig.for_model(model, friction=friction), runtime.settings()["precision"])
        self.pc = M.pair_constants(model, mat, mat)
        self.wpc = M.pair_constants(model, wall_mat or mat, None)
        self.dt = dt
        lo = -np.broadcast_to(np.asarray(domain, float), 3)
        self.domain_min, self.domain_max = lo, -lo
        self.n_walls = len(walls)
        self.eng = DEMEngine(self.cm, n=n, contact_slots=contact_slots, neighbour_slots=neighbour_slots,
                             pair_constants={(0, 0): self.pc}, n_materials=1, wall_specs=list(walls),
                             wall_pair_index={(0, w): self.wpc for w in range(len(walls))},
                             domain_min=lo, domain_max=-lo, gravity=gravity, dt=dt,
                             skin=skin_ratio * r_max, r_max=r_max, serial=serial, partner_atomics=partner_atomics)
        self.n = n
        self.skin = skin_ratio * r_max

    def load(self, x, v=None, w=None, r=None, walls_on=True):
        n = self.n
        x = np.asarray(x, float)
        v = np.zeros((n, 3)) if v is None else np.asarray(v, float)
        w = np.zeros((n, 3)) if w is None else np.asarray(w, float)
        r = np.asarray(r, float)
        self.r = r
        self.m = sphere_mass(self.mat.density, r)
        self.inertia = 0.4 * self.m * r * r
        self.eng.load(x, v, w, r, [self.mat.density], np.zeros(n, np.int32), np.zeros(n, bool))
        if not walls_on:  # (load()'s first force evaluation had them on: nothing may touch a wall at load)
            for k in range(self.n_walls):
                self.eng.set_wall(k, False)

    def impose(self, x, v, w):
        """Make the coming step evaluate the forces at positions x with velocities v, w
        (module docstring)."""
        e = self.eng
        f, tq = e.f.to_numpy(), e.tq.to_numpy()
        e.x.from_numpy(np.ascontiguousarray(x - self.dt * v, dtype=float))
        e.v.from_numpy(np.ascontiguousarray(v - 0.5 * self.dt * f / self.m[:, None]))
        e.w.from_numpy(np.ascontiguousarray(w - 0.5 * self.dt * tq / self.inertia[:, None]))

    def pair_state(self, i, j):
        """The contact-state record of pair (i < j) as a dict of numpy values, or None."""
        row = self.eng.find_contact(i, j)
        if row < 0:
            return None
        return self.eng.contact_state(row)

    def pair_q_state(self, i, j):
        """Q of pair (i, j) from the line-rule state, q t̂ + q_⊥ (n × t̂) with n the unit vector
        from j to i (None for the spring models)."""
        st = self.pair_state(i, j)
        if st is None or "q" not in st:
            return None
        x = self.eng.x.to_numpy()
        nrm = (x[i] - x[j]) / np.linalg.norm(x[i] - x[j])
        return st["q"] * st["t_dir"] + st["q_perp"] * np.cross(nrm, st["t_dir"])

    def pair_q_torque(self, i, x):
        """Q (the tangential force; the force on i is −Q) recovered from i's torque,
        tq_i = (r_i − δ/2) n × Q, with n and δ from the positions x the forces were computed at
        (i's only contact is with i + 1)."""
        d = x[i] - x[i + 1]
        dist = np.linalg.norm(d)
        nrm = d / dist
        arm = self.r[i] - 0.5 * (self.r[i] + self.r[i + 1] - dist)
        return np.cross(self.eng.tq.to_numpy()[i] / arm, nrm)


def parking(n, corner, spacing):
    """n spectator positions on a grid from corner (spaced far beyond any contact reach)."""
    k = int(math.ceil(n ** (1 / 3)))
    g = np.stack(np.meshgrid(*(np.arange(k),) * 3, indexing="ij"), -1).reshape(-1, 3)[:n]
    return np.asarray(corner, float) + spacing * g


def wall_plane(z):
    return dict(type="plane", point=[0.0, 0.0, z], normal=[0.0, 0.0, 1.0])


Z_WALL = -0.01
_M_GLASS = float(sphere_mass(GLASS.density, R_GLASS))
_ES_GLASS = M.effective_modulus(GLASS, GLASS)
# the elastic rig's dt: t_c/200 of the pair impact at 1 m/s
DT_GLASS = hertz_tc(_M_GLASS / 2, R_GLASS / 2, _ES_GLASS, 1.0) / 200.0

BEADS_WALL = calibrated(BEADS, R_BEAD)      # a bead on the wall: R* = R
BEADS_PAIR = calibrated(BEADS, R_BEAD / 2)  # two beads: R* = R/2
_M_BEAD = float(sphere_mass(BEADS.density, R_BEAD))
_ES_WALL = M.effective_modulus(BEADS, None)
_ES_BEADS = M.effective_modulus(BEADS, BEADS)
_PY_WALL = M.yield_force(_ES_WALL, R_BEAD, BEADS.yield_stress)


def yield_velocity(e_star, r_star, m_star, p_y):
    """Impact speed whose Hertz peak force is P_Y: ½ m* v_Y² = (2/5) P_Y δ_Y (epdem.restitution_refs)."""
    delta_y = (3.0 * p_y * r_star / (4.0 * e_star)) ** (2.0 / 3.0) / r_star
    return math.sqrt(2.0 * 0.4 * p_y * delta_y / m_star)


V_Y_WALL = yield_velocity(_ES_WALL, R_BEAD, _M_BEAD, _PY_WALL)  # ≈ 0.015 m/s
EP_SPEEDS = V_Y_WALL * np.array([0.2, 2.0, 6.0, 20.0])
# the bead rigs' dt: t_c/250 of the fastest wall impact (Hertz; the plastic loading is softer
# and the unloading stiffness 2E*a_ep stays within a few times the Hertz one at these speeds)
DT_BEADS = hertz_tc(_M_BEAD, R_BEAD, _ES_WALL, EP_SPEEDS.max()) / 250.0
N_BEADS = 40
BEAD_DOMAIN = 0.05
BEAD_PARK = (0.02, 0.02, 0.02)  # spectators: a grid with 5 R spacing in the (+, +, +) corner


def make_elastoplastic_rig(serial=None, partner_atomics=None):
    """Elasto-plastic (VQZ NFD + Algorithm 3.1, friction on), 40 beads, a plane wall at
    z = −0.01; C_a, K_c calibrated for the pair and for the wall contact. serial, partner_atomics:
    DEMEngine's (None: by N, so serial for these 40 beads on the CPU; the backend's, the inbox)."""
    return Rig("elastoplastic", BEADS_PAIR, n=N_BEADS, r_max=1.1 * R_BEAD, dt=DT_BEADS,
               walls=[wall_plane(Z_WALL)], wall_mat=BEADS_WALL, domain=BEAD_DOMAIN, serial=serial,
               partner_atomics=partner_atomics)


@pytest.fixture(scope="module")
def rt():
    from epdem.kernels import runtime

    return runtime.init()  # cpu, f64: the settings of tests/conftest.py


@pytest.fixture(scope="module")
def elastic_rig(rt):
    """Elastic (Hertz + the elastic TFD, friction on), 3 glass spheres, a plane wall at z = −0.01."""
    return Rig("elastic", GLASS, n=3, r_max=R_GLASS, dt=DT_GLASS, walls=[wall_plane(Z_WALL)])


@pytest.fixture(scope="module")
def plastic_rig(rt):
    return make_elastoplastic_rig()


def make_hm_rig(serial=None, partner_atomics=None):
    """Hertz–Mindlin (LIGGGHTS hertz/history, e = 0.5), 40 beads, no walls. r_max = 4 R for the
    big sphere of the overflow test (the cell size must cover the largest contact reach)."""
    return Rig("hertz-mindlin", BEADS, n=N_BEADS, r_max=4.0 * R_BEAD, dt=DT_BEADS, domain=BEAD_DOMAIN,
               skin_ratio=0.05, serial=serial, partner_atomics=partner_atomics)


@pytest.fixture(scope="module")
def hm_rig(rt):
    return make_hm_rig()


@pytest.fixture(scope="module")
def rigs(elastic_rig, plastic_rig, hm_rig):
    return {"elastic": elastic_rig, "elastoplastic": plastic_rig, "hertz-mindlin": hm_rig}


# ----------------------------------------------------------------------------- 1. elastic impacts
def crossing_times(deltas, dt):
    """Start and end of the contact from the overlap after each step (step k ends at
    t = (k + 1) dt), by linear interpolation of the zero crossings: δ(t) is linear at both ends,
    where P ∝ δ^{3/2} vanishes."""
    k_in = int(np.argmax(deltas > 0))
    k_out = k_in + int(np.argmax(deltas[k_in:] <= 0))
    t = (np.arange(deltas.size) + 1) * dt
    t_in = t[k_in - 1] + dt * (-deltas[k_in - 1]) / (deltas[k_in] - deltas[k_in - 1])
    t_out = t[k_out - 1] + dt * deltas[k_out - 1] / (deltas[k_out - 1] - deltas[k_out])
    return t_in, t_out


def run_impact(rig, overlap_of, steps_max):
    """Step until the contact has begun and ended; the overlap after each step."""
    deltas, started = [], False
    for _ in range(steps_max):
        rig.eng.step()
        d = overlap_of(rig.eng.x.to_numpy())
        deltas.append(d)
        if d > 0:
            started = True
        elif started:
            break
    return np.array(deltas)


@pytest.mark.parametrize("target", ["pair", "wall"])
def test_elastic_head_on_impact_matches_hertz(elastic_rig, target):
    rig = elastic_rig
    r, m = R_GLASS, _M_GLASS
    v0 = 1.0  # approach speed
    gap = 2.5 * v0 * rig.dt  # the contact begins during step 3
    x = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.015, 0.015, 0.015]])
    v = np.zeros((3, 3))
    if target == "pair":
        x[0, 0], x[1, 0] = -r - gap / 2, r + gap / 2
        v[0, 0], v[1, 0] = v0 / 2, -v0 / 2
        m_star, r_star, e_star = m / 2, r / 2, _ES_GLASS
        rig.load(x, v, r=np.full(3, r))
        deltas = run_impact(rig, lambda xx: 2 * r - np.linalg.norm(xx[1] - xx[0]), 2000)
        vv = rig.eng.v.to_numpy()
        e = (vv[1, 0] - vv[0, 0]) / v0
    else:
        x[0] = [0.0, 0.0, Z_WALL + r + gap]
        x[1] = [0.01, 0.0, 0.0]
        v[0, 2] = -v0
        m_star, r_star, e_star = m, r, M.effective_modulus(GLASS, None)
        rig.load(x, v, r=np.full(3, r))
        deltas = run_impact(rig, lambda xx: r - (xx[0, 2] - Z_WALL), 2000)
        e = rig.eng.v.to_numpy()[0, 2] / v0
    assert rig.eng.check_errors() == (0, 0)
    assert deltas.max() > 0 and deltas[-1] <= 0, "the impact did not finish"
    t_in, t_out = crossing_times(deltas, rig.dt)
    tc_brief = hertz_tc(m_star, r_star, e_star, v0)
    tc_exact = hertz_tc(m_star, r_star, e_star, v0, hertz_tc_coefficient())
    dmax_ref = hertz_delta_max(m_star, r_star, e_star, v0)
    print(f"\n{target}: e − 1 = {e - 1:.2e}, t_c/t_c(2.87) = {(t_out - t_in) / tc_brief:.6f}, "
          f"t_c/t_c(2.8683) = {(t_out - t_in) / tc_exact:.6f}, δmax/Hertz = {deltas.max() / dmax_ref:.6f}, "
          f"{(deltas > 0).sum()} steps in contact")
    # no force acts before the contact: it begins at gap/v0 (the interpolation is exact there)
    assert abs(t_in - gap / v0) < 1e-3 * rig.dt
    # e = 1 within 1e-3: velocity Verlet at ~200 steps per contact returns the energy
    # of a conservative collision to O(dt²); measured |e − 1| ≤ 1.5e-6
    assert abs(e - 1.0) < 1e-3
    # contact time and maximum overlap within 1 % of Hertz (hertz_tc, hertz_delta_max); the measured
    # t_c is 0.9994 of the 2.87 formula, which is the rounding of its constant
    assert abs((t_out - t_in) / tc_brief - 1.0) < 0.01
    assert abs(deltas.max() / dmax_ref - 1.0) < 0.01
    # tighter, against the exact constant: the time integration (O(dt²)) and the end-point
    # interpolation are ≲ 1e-4 at 200 steps per contact (measured 1.7e-5); the peak is sampled
    # at steps, at most dt/2 from it: δ ≥ δmax (1 − (π dt/(2 t_c))²/2) ≈ δmax (1 − 3e-5)
    # (measured 1.5e-5 and 3e-5 low)
    assert abs((t_out - t_in) / tc_exact - 1.0) < 1e-3
    assert abs(deltas.max() / dmax_ref - 1.0) < 1e-3


# ----------------------------------------------------------------------------- 2. elasto-plastic impacts
def quasi_static_restitution(sc, pc, r_star, m_star, speeds):
    """e = √(W_out/W_in) of the single-contact law (epdem.kernels.single_contact: the same
    ContactModel.evaluate the DEM calls) for a load to δ_max and back, with δ_max from
    ½ m* v² = W_in = ∫₀^δmax P dδ (trapezoids on fine grids)."""
    sc.set_pair(pc, r_star, m_star)

    def run(overlap):
        overlap = np.ascontiguousarray(overlap, float)
        out_f = np.zeros((overlap.size, 7))
        out_i = np.zeros((overlap.size, 2), np.int32)
        sc.displacement_driven(overlap, np.zeros_like(overlap), out_f, out_i)
        return out_f[:, 0]

    # 1) virgin curves to 3× the Hertz δ_max (the plastic curve is softer) → cumulative work → δ_max
    n_fine = 20000
    grids = [3.0 * hertz_delta_max(m_star, r_star, pc["e_star"], v) * np.linspace(0.0, 1.0, n_fine + 1)
             for v in speeds]
    p = run(np.concatenate([np.append(g, -1.0) for g in grids]))  # −1: separate, fresh contact
    d_max = []
    for k, (g, v) in enumerate(zip(grids, speeds)):
        pk = p[k * (n_fine + 2): k * (n_fine + 2) + n_fine + 1]
        work = np.concatenate([[0.0], np.cumsum(0.5 * (pk[1:] + pk[:-1]) * np.diff(g))])
        assert work[-1] > 0.5 * m_star * v**2
        d_max.append(np.interp(0.5 * m_star * v**2, work, g))
    # 2) load to δ_max and unload to 0
    n = 8000
    segs = [np.concatenate([dm * np.linspace(0.0, 1.0, n + 1), dm * np.linspace(1.0, 0.0, n + 1)[1:], [-1.0]])
            for dm in d_max]
    p = run(np.concatenate(segs))
    e = []
    for k, dm in enumerate(d_max):
        pk = p[k * (2 * n + 2): (k + 1) * (2 * n + 2) - 1]
        work = 0.5 * (pk[1:] + pk[:-1]) * np.diff(segs[k][:-1])
        e.append(math.sqrt(-work[n:].sum() / work[:n].sum()))
    return np.array(e), np.array(d_max)


def test_elastoplastic_wall_impact_restitution(plastic_rig, single_contact_driver):
    rig = plastic_rig
    r, m = R_BEAD, _M_BEAD
    e_dem, d_dem, p_max = [], [], []
    for v0 in EP_SPEEDS:
        x = parking(N_BEADS, BEAD_PARK, 5 * R_BEAD)
        gap = 2.5 * v0 * rig.dt  # the contact begins during step 3
        x[0] = [0.0, 0.0, Z_WALL + r + gap]
        v = np.zeros((N_BEADS, 3))
        v[0, 2] = -v0
        rig.load(x, v, r=np.full(N_BEADS, r))
        e = rig.eng
        dmax, pmax, started = 0.0, 0.0, False
        for _ in range(4000):
            e.step()
            d = r - (e.x.to_numpy()[0, 2] - Z_WALL)
            if d > 0:
                started = True
                dmax = max(dmax, d)
                pmax = max(pmax, e.f.to_numpy()[0, 2])
            elif started:
                break
        assert started and d <= 0 and e.check_errors() == (0, 0)
        e_dem.append(e.v.to_numpy()[0, 2] / v0)
        d_dem.append(dmax)
        p_max.append(pmax)
    e_dem, d_dem, p_max = map(np.array, (e_dem, d_dem, p_max))
    e_qs, d_qs = quasi_static_restitution(single_contact_driver("elastoplastic"), rig.wpc, r, m, EP_SPEEDS)
    print("\nv/v_Y", EP_SPEEDS / V_Y_WALL, "\nP_max/P_Y", p_max / _PY_WALL, "\ne DEM", e_dem,
          "\ne quasi-static", e_qs, "\nδmax DEM/quasi-static − 1", d_dem / d_qs - 1)
    # well below yield (0.2 v_Y, P_max < P_Y): elastic, e = 1 within 1e-3 (the integrator's energy
    # error, as in test_elastic_head_on_impact_matches_hertz)
    assert p_max[0] < _PY_WALL and abs(e_dem[0] - 1.0) < 1e-3
    # above yield: e < 1 and falling with speed (measured 0.982, 0.946, 0.876 at 2, 6, 20 v_Y:
    # steps of ≥ 0.03, far above any numerical error)
    assert np.all(p_max[1:] > _PY_WALL)
    assert np.all(e_dem[1:] < 1.0 - 1e-2)
    assert np.all(np.diff(e_dem) < -1e-2)
    # DEM against the quasi-static law. The law is rate-independent and undamped, so the
    # impact obeys ½ m v_out² = W_out(δmax) exactly; the DEM differs only by the time
    # integration (O(dt²)) and by the plastic state freezing at the last virgin step (δmax hit
    # at a step); the reference's quadrature is ~1e-7. Measured ≤ 1e-6 in e and ≤ 5e-6 in δmax
    # at 250-650 steps per contact; 1e-4 is a wide margin.
    np.testing.assert_allclose(e_dem, e_qs, rtol=1e-4)
    np.testing.assert_allclose(d_dem, d_qs, rtol=1e-4)


# ----------------------------------------------------------------------------- 3. momentum
def cluster(seed, n, spacing=2.2, v_rms=0.3, w_rms=150.0):
    """n beads (radii 0.9–1.1 R) on a jittered cubic lattice around the origin, random
    velocities with zero total momentum and random spins."""
    rng = np.random.default_rng(seed)
    k = int(math.ceil(n ** (1 / 3)))
    g = (np.arange(k) - (k - 1) / 2) * spacing * R_BEAD
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)[:n]
    x = x + rng.uniform(-0.05, 0.05, x.shape) * R_BEAD
    r = R_BEAD * rng.uniform(0.9, 1.1, n)
    m = sphere_mass(BEADS.density, r)
    v = rng.normal(0.0, v_rms, x.shape)
    v -= (m[:, None] * v).sum(0) / m.sum()
    w = rng.normal(0.0, w_rms, x.shape)
    return x, v, w, r


def momenta(rig):
    e = rig.eng
    x, v, w = e.x.to_numpy(), e.v.to_numpy(), e.w.to_numpy()
    m, inertia = rig.m, rig.inertia
    p = (m[:, None] * v).sum(0)
    c = (m[:, None] * x).sum(0) / m.sum()
    orbital = np.cross(x - c, m[:, None] * v)
    ang = orbital.sum(0) + (inertia[:, None] * w).sum(0)  # about the centre of mass, spin included
    # the scales round-off is relative to: Σ|m v| and Σ(|(x − c) × m v| + I|ω|)
    p_scale = (m * np.linalg.norm(v, axis=1)).sum()
    l_scale = np.linalg.norm(orbital, axis=1).sum() + (inertia * np.linalg.norm(w, axis=1)).sum()
    return p, ang, p_scale, l_scale


@pytest.mark.parametrize("model", ["hertz-mindlin", "elastoplastic"])
def test_momentum_conserved_without_walls(rigs, model):
    rig = rigs[model]
    x, v, w, r = cluster(7, N_BEADS)
    assert x[:, 2].min() - r.max() > Z_WALL + 0.003  # the plastic rig's wall is off, and far anyway
    rig.load(x, v, w, r, walls_on=False)
    p0, l0, ps0, ls0 = momenta(rig)
    assert np.linalg.norm(p0) < 1e-15 * ps0
    contacts, worst_p, worst_l = 0, 0.0, 0.0
    for _ in range(120):
        rig.eng.step(25)
        contacts += rig.eng.observe()["contacts"]  # contact count, sampled every 25 steps
        p, ang, _, _ = momenta(rig)
        worst_p = max(worst_p, np.linalg.norm(p - p0) / ps0)
        worst_l = max(worst_l, np.linalg.norm(ang - l0) / ls0)
    obs = rig.eng.observe()
    ke0 = 0.5 * (rig.m * (v**2).sum(1)).sum() + 0.5 * (rig.inertia * (w**2).sum(1)).sum()
    ke1 = obs["kinetic_translational"] + obs["kinetic_rotational"]
    print(f"\n{model}: Σ sampled contacts {contacts}, rebuilds {rig.eng.rebuilds}, KE {ke1 / ke0:.3f} of "
          f"initial, max |Δp|/Σ|mv| {worst_p:.2e}, max |ΔL|/scale {worst_l:.2e}")
    assert rig.eng.check_errors() == (0, 0) and obs["mobile"] == N_BEADS
    assert contacts >= 50 and ke1 < 0.9 * ke0  # the cluster did collide (and dissipate)
    # pair forces are equal and opposite (pair-once, j's share added atomically): Σ m v changes
    # only by the round-off of the sums (measured 2e-16; 1e-14 allows for ~1e5 additions)
    assert worst_p < 1e-14
    # the torque arms r_i − δ/2 and r_j − δ/2 add up to |x_i − x_j|, so each pair's forces and
    # torques have zero moment about any point; velocity Verlet keeps L exactly in discrete
    # time (the drift adds Σ v × m v = 0): round-off only (measured ~1e-14)
    assert worst_l < 1e-12


@pytest.mark.parametrize("model", ["elastoplastic", "hertz-mindlin"])
def test_serial_and_parallel_stepping_agree_bit_for_bit(rigs, model, monkeypatch):
    """Small engines step on one thread, the steps between two rebuilds in one launch
    (DEMEngine serial); larger ones launch once per step with parallel loops. Both run the same
    arithmetic in the same order (each particle's sums are its own, in row order), so a
    cluster thrown at the wall — plastic pair and wall impacts, sliding, dozens of rebuilds —
    must give identical positions, velocities, spins and contact states, whatever the chunks
    (Hertz–Mindlin: the cluster alone, its rig has no wall). Compiled alike: the parallel
    stepping kernel compiles with Taichi's CFG optimization (epdem.kernels.runtime.full_optimization),
    which changes its arithmetic at round-off, so here it compiles as the serial one does."""
    from epdem.kernels import runtime

    monkeypatch.setattr(runtime, "full_optimization", contextlib.nullcontext)
    serial = rigs[model]
    parallel = {"elastoplastic": make_elastoplastic_rig, "hertz-mindlin": make_hm_rig}[model](serial=False)
    assert serial.eng.serial and not parallel.eng.serial
    x, v, w, r = cluster(11, N_BEADS, v_rms=0.5)
    v[:, 2] -= 2.0  # onto the wall at z = −0.01, ~2 mm below the cluster: ~130 v_Y
    chunks = [1, 7, 25, 200, 3, 64] * 6
    runs = []
    for rig in (serial, parallel):
        rig.load(x, v, w, r)
        rebuilds0 = rig.eng.rebuilds
        pair_contacts = wall_contacts = 0  # sampled after each chunk
        for k in chunks:
            rig.eng.step(k)
            pair_contacts += rig.eng.observe()["contacts"]
            wall_contacts += int(rig.eng.wtouch.to_numpy().sum())
        assert rig.eng.check_errors() == (0, 0)
        e = rig.eng
        owner, partner, st, _rows = e.contacts()
        runs.append(dict(x=e.x.to_numpy(), v=e.v.to_numpy(), w=e.w.to_numpy(), time=e.time[None],
                         rebuilds=e.rebuilds - rebuilds0, owner=owner, partner=partner,
                         wall_touch=e.wtouch.to_numpy(), sampled=(pair_contacts, wall_contacts),
                         **{"st_" + k: a for k, a in st.items()},
                         **{"wst_" + k: a for k, a in e.wstate.to_numpy().items()}))
    a, b = runs
    print(f"\n{sum(chunks)} steps: {a['rebuilds']} rebuilds, pair and wall contacts sampled after each "
          f"of {len(chunks)} chunks: {a['sampled']}")
    assert a["rebuilds"] >= 20 and a["sampled"][0] >= 50
    if model == "elastoplastic":
        assert a["sampled"][1] >= 20
    assert a["time"] == b["time"] == pytest.approx(sum(chunks) * DT_BEADS, rel=1e-12)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_partner_atomics_give_the_inbox_results(rigs):
    """On a GPU a pair's force on its partner is added to the partner atomically, with no inbox
    (DEMEngine partner_atomics, epdem.kernels.backend); on the CPU it goes through the partner's
    inbox. Both sum the same contributions, in another order: the elasto-plastic cluster thrown at
    the wall (pair and wall contacts, plastic impacts, sliding, rebuilds) must follow the same
    trajectory to round-off (measured: identical after 1,800 steps; 1e-15 m and 1e-12 m/s allow the
    reordered sums' round-off to grow a little), and the atomic engine has no inbox to allocate."""
    inbox = rigs["elastoplastic"]
    atomic = make_elastoplastic_rig(partner_atomics=True)
    assert atomic.eng.partner_atomics and not inbox.eng.partner_atomics
    assert not hasattr(atomic.eng, "inbox") and atomic.eng.memory_bytes()["total"] < inbox.eng.memory_bytes()["total"]
    x, v, w, r = cluster(11, N_BEADS, v_rms=0.5)
    v[:, 2] -= 2.0  # onto the wall at z = −0.01, ~2 mm below the cluster: ~130 v_Y
    runs = []
    for rig in (inbox, atomic):
        rig.load(x, v, w, r)
        contacts = 0
        for _ in range(12):
            rig.eng.step(150)
            contacts += rig.eng.observe()["contacts"] + int(rig.eng.wtouch.to_numpy().sum())
        assert rig.eng.check_errors() == (0, 0)
        runs.append((rig.eng.x.to_numpy(), rig.eng.v.to_numpy(), rig.eng.w.to_numpy(), contacts))
    (xa, va, wa, ca), (xb, vb, wb, cb) = runs
    assert ca == cb and ca >= 50
    assert np.max(np.abs(xb - xa)) <= 1e-15
    assert np.max(np.abs(vb - va)) <= 1e-12 and np.max(np.abs(wb - wa)) * R_BEAD <= 1e-12


# ----------------------------------------------------------------------------- 4. rigid rotation
def rot_z(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class DrivenPair:
    """Particles 0 and 1 of a rig pressed together by a small overlap along x (radii r0, r1),
    moved kinematically (module docstring); the other particles are spectators."""

    def __init__(self, rig, r0, r1, overlap, spectators):
        self.rig = rig
        self.r = np.concatenate([[r0, r1], np.full(rig.n - 2, r1)])
        d = r0 + r1 - overlap
        self.c = np.array([0.0, 0.0, 0.0])
        self.rel = np.array([[-d * r1 / (r0 + r1), 0.0, 0.0], [d * r0 / (r0 + r1), 0.0, 0.0]])  # from c
        self.spectators = spectators
        self.overlap = overlap
        mat = rig.mat
        self.e_star = M.effective_modulus(mat, mat)
        self.g_eff = M.effective_shear(mat, mat)
        self.r_star = r0 * r1 / (r0 + r1)
        self.p = hertz_force(self.e_star, self.r_star, overlap)  # elastic estimate
        self.mu = mat.friction

    def state(self, theta, omega, v_shear=None):
        n = self.rig.n
        x = np.vstack([self.c + self.rel @ rot_z(theta).T, self.spectators])
        v = np.zeros((n, 3))
        w = np.zeros((n, 3))
        om = np.array([0.0, 0.0, omega])
        v[:2] = np.cross(om, x[:2] - self.c)
        w[:2] = om
        if v_shear is not None:
            v[0] += 0.5 * v_shear
            v[1] -= 0.5 * v_shear
        return x, v, w

    def load(self, theta=0.0, omega=0.0, v_shear=None):
        self.rig.load(*self.state(theta, omega, v_shear), r=self.r, walls_on=False)

    def drive(self, steps, theta0, omega, v_shear=None):
        """Prescribe the motion for `steps` steps from angle theta0 (step k evaluates the
        contact at theta0 + (k + 1) Ω dt); returns per step Q from the torque and the angle of
        x_1 − x_0, and Q from the contact state after the last step (None for spring models)."""
        rig, dt = self.rig, self.rig.dt
        qt, th = [], []
        for k in range(steps):
            theta = theta0 + omega * (k + 1) * dt
            rig.impose(*self.state(theta, omega, v_shear))
            rig.eng.step()
            x = rig.eng.x.to_numpy()
            qt.append(rig.pair_q_torque(0, x))
            th.append(math.atan2(x[1, 1] - x[0, 1], x[1, 0] - x[0, 0]))
        return np.array(qt), np.array(th), rig.pair_q_state(0, 1)


ROTATION_STEPS = 1000
OMEGA_DT = 5e-4  # rotation per step: 1000 steps turn the pair by 0.5 rad (29°)


@pytest.mark.parametrize("model", ["elastic", "elastoplastic", "hertz-mindlin"])
def test_rigid_rotation_gives_no_tangential_force(rigs, model):
    rig = rigs[model]
    r0 = R_GLASS if model == "elastic" else R_BEAD
    spectators = (np.array([[0.015, 0.015, 0.015]]) if rig.n == 3 else parking(rig.n - 2, BEAD_PARK, 5 * R_BEAD))
    pair = DrivenPair(rig, r0, 0.8 * r0, 0.01 * r0, spectators)
    omega = OMEGA_DT / rig.dt

    # (a) a fresh contact in rigid rotation: Q stays ~0
    pair.load(0.0, omega)
    p_start = np.linalg.norm(rig.eng.f.to_numpy()[0])
    phi = pair.mu * p_start
    if model != "elastoplastic":  # Hertz (the VQZ curve is softer: 0.91 of it here, 5 P_Y)
        assert p_start == pytest.approx(pair.p, rel=1e-12)
    qt, th, _ = pair.drive(ROTATION_STEPS, 0.0, omega)
    p_now = np.linalg.norm(rig.eng.f.to_numpy()[0])
    assert rig.eng.check_errors() == (0, 0)
    assert th[-1] > 0.49  # it did turn (0.5 rad)
    # the overlap is held exactly by the prescribed motion: P stays, to round-off (measured ≤ 2e-14)
    assert p_now == pytest.approx(p_start, rel=1e-10)
    q_fresh = np.abs(np.linalg.norm(qt, axis=1)).max() / phi
    print(f"\n{model}: fresh contact, max |Q|/μP = {q_fresh:.2e} over {th[-1]:.3f} rad, P/P_start − 1 = "
          f"{p_now / p_start - 1:.1e}, rebuilds {rig.eng.rebuilds}")
    # the relative velocity at the contact point of a rigid motion is zero (the arms r_i − δ/2 and
    # r_j − δ/2 add up to |x_i − x_j|), up to round-off: ~1e-16 Ω d per step, a Q of ~1e-13 μP
    # over 1000 steps (measured ≤ 1.2e-13). A wrong spin sign, arm or frame would slip by ~Ω d dt
    # per step and reach |Q| = μP within a few dozen steps.
    assert q_fresh < 1e-10

    # (b) a loaded contact: shear it at rest to |Q| ≈ 0.4 μP along (ŷ + ẑ)/√2 (half in the plane
    # of rotation, half along Ω), then rotate it rigidly: |Q| is kept and Q turns with the pair
    pair.load(0.0, 0.0)
    a = math.sqrt(pair.r_star * pair.overlap)
    k_t0 = 8.0 * a * pair.g_eff
    slide = 1.5 * phi / k_t0  # Mindlin: full sliding at δ = 3μP/(2 K_T0)
    n_load = 100
    u = 0.25 * slide / (n_load * rig.dt)
    shear = u * np.array([0.0, 1.0, 1.0]) / math.sqrt(2.0)
    pair.drive(n_load, 0.0, 0.0, shear)
    qt1, _, _ = pair.drive(1, 0.0, 0.0)  # a step at rest drops hertz-mindlin's tangential damping
    q1 = qt1[-1]
    assert 0.2 * phi < np.linalg.norm(q1) < 0.9 * phi
    qt2, th2, q2_state = pair.drive(ROTATION_STEPS, 0.0, omega)  # the shear held θ = 0
    q2 = qt2[-1]
    keep = np.linalg.norm(q2) / np.linalg.norm(q1) - 1.0
    follow = np.linalg.norm(q2 - rot_z(th2[-1]) @ q1) / np.linalg.norm(q1)
    print(f"{model}: loaded |Q|/μP = {np.linalg.norm(q1) / phi:.3f}, after {th2[-1]:.3f} rad: "
          f"|Q| ratio − 1 = {keep:.6e}, |Q − R(θ)Q₀|/|Q₀| = {follow:.2e}")
    assert rig.eng.check_errors() == (0, 0)
    dth = OMEGA_DT
    if model == "hertz-mindlin":
        # LIGGGHTS projects ξ onto the new tangent plane without rescaling: the in-plane half
        # shrinks by cos(Ω dt) per step, |Q|/|Q₀| = √((cos^{2N}(Ω dt) + 1)/2) ≈ 1 − N (Ω dt)²/4
        # = 1 − 6.2e-5
        expected = math.sqrt((math.cos(dth) ** (2 * ROTATION_STEPS) + 1.0) / 2.0) - 1.0
        assert keep == pytest.approx(expected, rel=1e-3)
    else:
        # t̂ and Q_⊥ are projected and rescaled to their length each step: |Q| is kept to
        # round-off (measured ≤ 1e-11)
        assert abs(keep) < 1e-9
    # direction: projecting then rescaling is a rotation only to first order; it tilts Q towards
    # Ω by ~(Ω dt)²/4 per step, N (Ω dt)²/4 = 6.2e-5 here
    assert follow < 10 * ROTATION_STEPS * dth**2 / 4
    if model != "hertz-mindlin":
        # the stored Q (q t̂ + Q_⊥) is the one the torque carries: arm r_i − δ/2 (round-off)
        np.testing.assert_allclose(q2_state, q2, rtol=0, atol=1e-9 * phi)


# ----------------------------------------------------------------------------- 5. rebuilds
def sheared_pair_history(rig, spectator_speed, n_steps=600, force_rebuild_every=0):
    """Particles 0, 1 of the elastic rig held with an overlap of 1 % R and sheared along ŷ at a
    constant rate for n_steps/2 steps, then back; particle 2 a spectator flying along x at
    spectator_speed (a fast one makes the engine rebuild its neighbour list every few steps, as
    any displacement beyond skin/2 does). Returns Q per step, the rebuild count of the drive,
    and the pair's K_T0 and μP."""
    r = R_GLASS
    overlap = 0.01 * r
    d = 2 * r - overlap
    x = np.array([[-d / 2, 0.0, 0.0], [d / 2, 0.0, 0.0], [-0.017, 0.015, 0.0]])
    spec_v = np.array([spectator_speed, 0.0, 0.0])
    rig.load(x, np.vstack([np.zeros((2, 3)), spec_v]), r=np.full(3, r))
    r_star = r / 2
    p = hertz_force(_ES_GLASS, r_star, overlap)
    k_t0 = 8.0 * math.sqrt(r_star * overlap) * M.effective_shear(GLASS, GLASS)
    phi = GLASS.friction * p
    u = 0.7 * (1.5 * phi / k_t0) / (0.5 * n_steps * rig.dt)  # forward to 0.7 of the sliding displacement
    rebuilds0 = rig.eng.rebuilds
    qs = []
    for k in range(n_steps):
        s = u if k < n_steps // 2 else -u
        xk = x.copy()
        xk[2] += spec_v * (k + 1) * rig.dt
        v = np.array([[0.0, 0.5 * s, 0.0], [0.0, -0.5 * s, 0.0], spec_v])
        rig.impose(xk, v, np.zeros((3, 3)))
        rig.eng.step()
        if force_rebuild_every and (k + 1) % force_rebuild_every == 0:
            rig.eng.rebuild()
        q = rig.pair_q_state(0, 1)
        qs.append(np.full(3, np.nan) if q is None else q)
    assert rig.eng.check_errors() == (0, 0)
    return np.array(qs), rig.eng.rebuilds - rebuilds0, k_t0 * u * rig.dt, phi


def test_contact_history_survives_neighbour_rebuilds(elastic_rig):
    rig = elastic_rig
    fast = 0.5 * rig.skin / (4 * rig.dt)  # skin/2 in 4 steps
    q_a, rebuilds_a, dq_max, phi = sheared_pair_history(rig, fast)
    q_b, rebuilds_b, _, _ = sheared_pair_history(rig, 0.0)
    qa = np.linalg.norm(q_a, axis=1)
    print(f"\nrebuilds {rebuilds_a} (fast spectator) and {rebuilds_b} (at rest); max |Q|/μP {qa.max() / phi:.3f}, "
          f"max |ΔQ|/(K_T0 u dt) {np.abs(np.diff(q_a[:, 1])).max() / dq_max:.4f}, "
          f"max |Q_A − Q_B|/μP {np.abs(q_a - q_b).max() / phi:.1e}")
    assert rebuilds_a >= 100 and rebuilds_b == 0
    assert not np.isnan(q_a).any()  # the slot was never lost
    # Q builds up along ŷ (to 0.84 μP: Mindlin at 0.7 of the sliding displacement), unloads
    # smoothly through 0 and reverses
    assert qa.max() > 0.5 * phi and q_a[:, 1].min() < -0.1 * phi
    # continuity: at constant P the tangent stiffness of Algorithm 3.1 never exceeds K_T0, so no
    # step changes Q by more than K_T0 u dt; a history lost in a rebuild would be a jump to 0
    assert np.abs(np.diff(q_a, axis=0)).max() <= dq_max * (1 + 1e-9)
    # a rebuild only re-links the history slots: the pair's arithmetic is the same with and
    # without rebuilds, so the two histories agree bit for bit
    np.testing.assert_array_equal(q_a, q_b)


def test_explicit_rebuild_between_steps_keeps_history(elastic_rig):
    rig = elastic_rig
    q_b, _, dq_max, phi = sheared_pair_history(rig, 0.0, n_steps=100)
    q_c, rebuilds_c, _, _ = sheared_pair_history(rig, 0.0, n_steps=100, force_rebuild_every=4)
    print(f"\nengine.rebuild() every 4 steps: max |Q_C − Q_B|/μP {np.abs(q_c - q_b).max() / phi:.2e} "
          f"({rebuilds_c} rebuilds)")
    assert rebuilds_c >= 25
    np.testing.assert_allclose(q_c, q_b, rtol=0, atol=1e-12 * phi)


# ----------------------------------------------------------------------------- 6. slot overflow
def dodecahedron():
    phi = (1 + 5**0.5) / 2
    pts = [(a, b, c) for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]
    for a in (-1, 1):
        for b in (-1, 1):
            pts += [(0, a / phi, b * phi), (a / phi, b * phi, 0), (a * phi, 0, b / phi)]
    pts = np.array(pts, float)
    return pts / np.linalg.norm(pts, axis=1)[:, None]


def fibonacci_sphere(n):
    i = np.arange(n) + 0.5
    polar = np.arccos(1 - 2 * i / n)
    az = math.pi * (1 + 5**0.5) * i
    return np.stack([np.cos(az) * np.sin(polar), np.sin(az) * np.sin(polar), np.cos(polar)], 1)


def big_and_small(rig, dirs, distance, big_index=0):
    """A big sphere (4 R) at the origin and len(dirs) beads at `distance` from it along dirs;
    the remaining particles parked. The big one gets index big_index, the beads the others."""
    rb = 4.0 * R_BEAD
    n = rig.n
    small = distance * dirs
    cc = np.linalg.norm(small[:, None] - small[None], axis=2)
    np.fill_diagonal(cc, 1.0)
    assert cc.min() > 2.2 * R_BEAD  # the beads do not touch each other
    park = parking(n - 1 - len(dirs), BEAD_PARK, 5 * R_BEAD)
    others = np.vstack([small, park])
    x = np.insert(others, big_index, [0.0, 0.0, 0.0], axis=0)
    r = np.insert(np.full(n - 1, R_BEAD), big_index, rb)
    rig.load(x, r=r)
    rig.eng.step(3)
    return rig.eng.check_errors()


def test_contact_slot_overflow_is_reported(hm_rig):
    rig = hm_rig
    K, Mn = rig.eng.k_slots, rig.eng.m_slots
    assert set(K) == {12} and set(Mn) == {32}
    rb = 4.0 * R_BEAD
    touching = rb + R_BEAD - 0.01 * R_BEAD
    # 20 beads touching the big sphere (index 0): all 20 pairs are stored in row 0 (a pair lives
    # with its lower index), 20 > K = 12 contact slots → code 1 (ERR_CONTACT_SLOTS), particle 0
    from epdem.kernels.dem import ERR_CONTACT_SLOTS, ERR_NEIGHBOUR_SLOTS

    assert big_and_small(rig, dodecahedron(), touching) == (ERR_CONTACT_SLOTS, 0)
    # the same with the big sphere last (index 20): each pair is stored by its bead → no overflow
    assert big_and_small(rig, dodecahedron(), touching, big_index=20) == (0, 0)
    # exactly K = 12 touching (icosahedron directions = the dodecahedron's face centres): fits
    ico = np.array([(0, a, b * (1 + 5**0.5) / 2) for a in (-1, 1) for b in (-1, 1)], float)
    ico = np.vstack([np.roll(ico, k, axis=1) for k in range(3)])
    ico /= np.linalg.norm(ico, axis=1)[:, None]
    assert big_and_small(rig, ico, touching) == (0, 0)
    assert rig.eng.observe()["max_contacts_per_particle"] == 12
    # 36 beads within reach (r_i + r_j + skin) but not touching: 36 > M = 32 neighbour slots
    # → code 2 (ERR_NEIGHBOUR_SLOTS), particle 0
    near = rb + R_BEAD + 0.5 * rig.skin
    assert big_and_small(rig, fibonacci_sphere(36), near) == (ERR_NEIGHBOUR_SLOTS, 0)
    # load() clears the error
    assert big_and_small(rig, ico, touching) == (0, 0)


# ----------------------------------------------------------------------------- 9. removal
def test_particles_leaving_the_domain_are_removed_and_counted(hm_rig):
    rig = hm_rig
    n, L = rig.n, BEAD_DOMAIN
    x = parking(n, (-0.02, -0.02, -0.02), 5 * R_BEAD)  # spectators spread out, at rest
    v = np.zeros((n, 3))
    r = np.full(n, R_BEAD)
    # five beads heading out through five faces, one already outside at load, and a touching
    # pair at the +z face whose outer bead leaves (its contact must end cleanly)
    e = L - 2e-4  # 0.2 mm inside
    leaving = {0: ([e, 0.0, 0.0], [2.0, 0.0, 0.0]), 1: ([-e, 0.0, 0.0], [-2.0, 0.1, 0.0]),
               2: ([0.0, e, 0.0], [0.0, 2.0, 0.0]), 3: ([0.0, -e, 0.0], [0.0, -2.0, 0.0]),
               4: ([0.0, 0.0, -e], [0.0, 0.0, -2.0]), 5: ([0.0, 0.0, L + R_BEAD], [0.0, 0.0, 0.0]),
               7: ([0.01, 0.01, e], [0.0, 0.0, 2.0])}
    for i, (xi, vi) in leaving.items():
        x[i], v[i] = xi, vi
    x[6] = x[7] - [0.0, 0.0, 1.98 * R_BEAD]  # touching 7, stays
    rig.load(x, v, r=r)
    assert rig.eng.removed_count[None] == 1  # particle 5, outside at load
    assert rig.eng.observe()["contacts"] == 1
    m = rig.m
    # 400 steps (0.47 ms): each leaver moves ~0.9 mm, past the boundary 0.2 mm away, and the
    # neighbour list is rebuilt (where escaped particles are removed) every ~60 steps
    rig.eng.step(400)
    removed = sorted(leaving)
    kind = rig.eng.kind.to_numpy()
    xx = rig.eng.x.to_numpy()
    obs = rig.eng.observe()
    print(f"\nremoved {rig.eng.removed_count[None]}, mass {rig.eng.removed_mass[None]:.4e} kg; kinds {kind[:8]}")
    assert rig.eng.check_errors() == (0, 0)
    assert rig.eng.removed_count[None] == len(removed)
    # removed mass: the sum of their masses (one addition per particle: round-off only)
    assert rig.eng.removed_mass[None] == pytest.approx(m[removed].sum(), rel=1e-14)
    assert np.all(kind[removed] == 0) and np.all(np.delete(kind, removed) == 1)
    assert obs["mobile"] == n - len(removed) and obs["contacts"] == 0
    assert np.all(np.isfinite(xx)) and np.all(np.isfinite(rig.eng.v.to_numpy()))
    stay = np.delete(np.arange(n), removed)
    assert np.all(np.abs(xx[stay]) < L)
    # (the bead left behind, 6, is dragged a little by hertz-mindlin's unclipped normal damping
    # as 7 separates at 2 m/s: LIGGGHTS' default, docs/contact-models.md; it stays, mobile)
    # stepping on after removal is fine, and load() resets the counters
    rig.eng.step(50)
    assert rig.eng.removed_count[None] == len(removed) and rig.eng.check_errors() == (0, 0)
    rig.load(parking(n, (-0.02, -0.02, -0.02), 5 * R_BEAD), r=r)
    assert rig.eng.removed_count[None] == 0 and rig.eng.removed_mass[None] == 0.0
    assert rig.eng.observe()["mobile"] == n


def test_particle_with_nan_position_is_removed(hm_rig):
    rig = hm_rig
    n = rig.n
    rig.load(parking(n, (-0.02, -0.02, -0.02), 5 * R_BEAD), r=np.full(n, R_BEAD))
    v = rig.eng.v.to_numpy()
    v[0, 0] = np.nan  # as a blown-up contact would leave it
    rig.eng.v.from_numpy(v)
    rig.eng.step(1)
    assert np.isnan(rig.eng.x.to_numpy()[0, 0])
    rig.eng.rebuild()  # where escaped (and NaN) particles are removed
    assert rig.eng.kind.to_numpy()[0] == 0 and rig.eng.removed_count[None] == 1


# ----------------------------------------------------------------------------- 7. wall geometry
S2 = 1.0 / math.sqrt(2.0)
NO_CONTACT = 1e30  # what gap returns outside a wall's extent (open cylinder and cone ends)

# (wall, [(point, distance, normal or None = only check |n| = 1)]), all worked out by hand
WALL_CASES = {
    "plane": (dict(type="plane", point=[0.0, 0.0, 1.0], normal=[0.0, 0.0, 2.0]), [
        ([0.3, -0.2, 1.5], 0.5, [0, 0, 1]),
        ([1.0, 1.0, 0.75], -0.25, [0, 0, 1]),          # behind the plane: negative
    ]),
    "plane-tilted": (dict(type="plane", point=[0.0, 0.0, 0.0], normal=[1.0, 1.0, 0.0]), [
        ([1.0, 0.0, 5.0], S2, [S2, S2, 0]),
    ]),
    # 2 × 1 in x, y about the origin, normal z: face (both sides), edge, corner, in-plane beyond an edge
    "rectangle": (dict(type="rectangle", center=[0.0, 0.0, 0.0], normal=[0.0, 0.0, 1.0], u=[1.0, 0.0, 0.0],
                       size=[2.0, 1.0]), [
        ([0.5, 0.2, 0.3], 0.3, [0, 0, 1]),
        ([0.5, 0.2, -0.3], 0.3, [0, 0, -1]),
        ([1.3, 0.1, 0.4], 0.5, [0.6, 0, 0.8]),          # nearest point (1, 0.1, 0) on the x edge
        ([1.2, -0.9, 0.4], 0.6, [1 / 3, -2 / 3, 2 / 3]),  # nearest point: the corner (1, −0.5, 0)
        ([0.0, 0.8, 0.0], 0.3, [0, 1, 0]),
    ]),
    # centre (1, 2, 3), normal y, u given off-plane as (1, 1, 0) → u = x, v = n × u = −z; 2 × 4
    "rectangle-rotated": (dict(type="rectangle", center=[1.0, 2.0, 3.0], normal=[0.0, 1.0, 0.0],
                               u=[1.0, 1.0, 0.0], size=[2.0, 4.0]), [
        ([2.6, 2.8, 3.5], 1.0, [0.6, 0.8, 0]),          # beyond the +x edge (a = 1.6 > 1), b = −0.5 inside
        ([1.5, 1.5, 1.5], 0.5, [0, -1, 0]),             # face, below (v extent ±2 along z)
        ([1.0, 2.0, 6.0], 1.0, [0, 0, 1]),              # in-plane beyond the z edge (|b| = 3 > 2)
    ]),
    # inside an open cylinder of radius 0.05, z ∈ [0, 0.1]
    "cylinder": (dict(type="cylinder", point=[0.0, 0.0, 0.0], axis=[0.0, 0.0, 1.0], radius=0.05, length=0.1), [
        ([0.03, 0.0, 0.05], 0.02, [-1, 0, 0]),
        ([0.02, 0.02, 0.01], 0.05 - 0.02 * math.sqrt(2), [-S2, -S2, 0]),
        ([0.0, 0.06, 0.05], -0.01, [0, -1, 0]),         # outside the shell: behind the wall
        ([0.03, 0.0, 0.12], NO_CONTACT, None),           # beyond the open ends
        ([0.03, 0.0, -0.001], NO_CONTACT, None),
    ]),
    "cylinder-x": (dict(type="cylinder", point=[1.0, 1.0, 1.0], axis=[2.0, 0.0, 0.0], radius=0.5, length=2.0), [
        ([1.5, 1.3, 1.0], 0.2, [0, -1, 0]),
    ]),
    # a 45° cone (hopper): outlet radius 0.01 at z = 0, radius 0.04 at z = 0.03; th = tr = 1/√2
    "cone": (dict(type="cone", point=[0.0, 0.0, 0.0], axis=[0.0, 0.0, 1.0], radius_bottom=0.01,
                  radius_top=0.04, height=0.03), [
        ([0.02, 0.0, 0.02], 0.01 * S2, [-S2, 0, S2]),    # radial gap to the surface 0.01 at this height
        ([0.0, 0.02, 0.02], 0.01 * S2, [0, -S2, S2]),
        ([0.005, 0.0, 0.006], 0.011 * S2, [-S2, 0, S2]),  # just above the rim's perpendicular
        ([0.045, 0.0, 0.02], -0.015 * S2, [-S2, 0, S2]),  # outside the wall: behind it
        ([0.02, 0.0, 0.06], NO_CONTACT, None),            # above the open top
        # outlet rim (a circle of radius 0.01 at z = 0): below it, and inside below the
        # perpendicular to the generator through the rim
        ([0.01, 0.0, -0.005], 0.005, [0, 0, -1]),
        ([0.005, 0.0, 0.002], math.hypot(0.005, 0.002), [-0.005 / math.hypot(0.005, 0.002), 0,
                                                         0.002 / math.hypot(0.005, 0.002)]),
        # on the axis: the nearest points form a circle; any of them will do, but the distance
        # is exact and the normal must be a unit vector at the right angle to the axis
        ([0.0, 0.0, 0.02], 0.03 * S2, "axis:0.70710678"),
        ([0.0, 0.0, -0.01], math.hypot(0.01, 0.01), "axis:-0.70710678"),  # below the outlet: the rim
    ]),
    # a thin plate z = 0 with a hole of radius 0.01: both faces, the rim, the hole's axis
    "orifice-circle": (dict(type="orifice", point=[0.0, 0.0, 0.0], normal=[0.0, 0.0, 1.0], shape="circle",
                            radius=0.01), [
        ([0.02, 0.0, 0.003], 0.003, [0, 0, 1]),
        ([0.02, 0.0, -0.003], 0.003, [0, 0, -1]),
        ([0.005, 0.0, 0.004], math.hypot(0.005, 0.004), [-0.005 / math.hypot(0.005, 0.004), 0,
                                                         0.004 / math.hypot(0.005, 0.004)]),
        ([0.0, -0.004, -0.003], math.hypot(0.006, 0.003), [0, 0.006 / math.hypot(0.006, 0.003),
                                                           -0.003 / math.hypot(0.006, 0.003)]),
        ([0.01, 0.0, 0.002], 0.002, [0, 0, 1]),         # over the rim itself: both branches agree
        ([0.0, 0.0, 0.01], math.hypot(0.01, 0.01), "axis:0.70710678"),
    ]),
    # a plate with a 0.02 × 0.01 hole (x half-width 0.01, y half-width 0.005)
    "orifice-rectangle": (dict(type="orifice", point=[0.0, 0.0, 0.0], normal=[0.0, 0.0, 1.0], shape="rectangle",
                               u=[1.0, 0.0, 0.0], size=[0.02, 0.01]), [
        ([0.008, 0.001, 0.001], math.hypot(0.002, 0.001), [-0.002 / math.hypot(0.002, 0.001), 0,
                                                           0.001 / math.hypot(0.002, 0.001)]),  # x edge
        ([0.0, 0.004, -0.002], math.hypot(0.001, 0.002), [0, -0.001 / math.hypot(0.001, 0.002),
                                                          -0.002 / math.hypot(0.001, 0.002)]),  # y edge
        ([0.009, 0.0045, 0.001], math.hypot(0.0005, 0.001), [0, -0.0005 / math.hypot(0.0005, 0.001),
                                                             0.001 / math.hypot(0.0005, 0.001)]),  # corner: y edge nearer
        ([0.015, 0.0, 0.003], 0.003, [0, 0, 1]),         # over the plate
        ([0.0, -0.02, -0.004], 0.004, [0, 0, -1]),
    ]),
}


@pytest.mark.parametrize("name", list(WALL_CASES))
def test_wall_gap_distance_and_normal(rt, name):
    wall, cases = WALL_CASES[name]
    from wall_support import gap_of  # here, not at the top: this file also runs as a script (--piles-f32)

    dist, nrm = gap_of(wall)([c[0] for c in cases])
    for (p, d_ref, n_ref), d, n in zip(cases, dist, nrm):
        # hand-computed values: the kernel differs by round-off only (f64, lengths ≤ 6)
        assert d == pytest.approx(d_ref, rel=1e-12, abs=1e-15), (name, p, d, d_ref)
        if d_ref == NO_CONTACT:
            continue
        assert np.linalg.norm(n) == pytest.approx(1.0, abs=1e-12), (name, p, n)
        if isinstance(n_ref, str):  # on an axis: n·axis fixed, the radial direction free
            axis = np.asarray(wall["axis"] if "axis" in wall else wall["normal"], float)
            axis /= np.linalg.norm(axis)
            assert n @ axis == pytest.approx(float(n_ref.split(":")[1]), abs=1e-8), (name, p, n)
        else:
            np.testing.assert_allclose(n, n_ref, rtol=0, atol=1e-12, err_msg=f"{name} {p}")


# ----------------------------------------------------------------------------- 8. f32 against f64
PILE_STEPS = 600
def pile_scene():
    """40 beads in a loose 4 × 5 × 2 block on the plane wall, the bottom layer just touching it,
    neighbours touching or overlapping by up to 3 % R, all moving down at 0.1 m/s (7 v_Y) with a
    little random velocity: the block lands, compacts and spreads."""
    rng = np.random.default_rng(3)
    g = np.stack(np.meshgrid(np.arange(4), np.arange(5), np.arange(2), indexing="ij"), -1).reshape(-1, 3)
    x = (g - [1.5, 2.0, 0.0]) * 1.98 * R_BEAD + rng.uniform(-0.01, 0.01, g.shape) * R_BEAD
    x[:, 2] += Z_WALL + 0.995 * R_BEAD
    v = np.array([0.0, 0.0, -0.1]) + rng.normal(0.0, 0.02, x.shape)
    return x, v, np.zeros_like(x), np.full(len(x), R_BEAD)


def run_pile(rig, friction):
    """The pile on the elasto-plastic rig, with the material's μ = 0.4 or with μ = 0 (set in the
    engine's pair tables after load(); the first evaluation at load is Q = 0 anyway)."""
    rig.load(*pile_scene())
    if not friction:
        rig.eng.pairs[0, 0].mu = 0.0
        rig.eng.wall_pairs[0, 0].mu = 0.0
    contacts = 0
    for _ in range(PILE_STEPS // 50):
        rig.eng.step(50)
        contacts += rig.eng.observe()["contacts"]
    return dict(x=rig.eng.x.to_numpy().astype(np.float64), v=rig.eng.v.to_numpy().astype(np.float64),
                err=np.array(rig.eng.check_errors()), contacts=contacts)


def _wants_f32(session):
    return any("f32" in item.nodeid for item in session.items)


@pytest.fixture(scope="module")
def f32_job(request, tmp_path_factory):
    """The f32 piles, run in a subprocess (Taichi is initialised once per process) started
    when the module starts, so that its compilation overlaps the other tests."""
    out = tmp_path_factory.mktemp("f32") / "piles.npz"
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    job = subprocess.Popen([sys.executable, os.path.abspath(__file__), "--piles-f32", str(out)],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=root)
    result = {}

    def get():
        if not result:
            log, _ = job.communicate(timeout=400)
            assert job.returncode == 0, log
            with np.load(out) as z:
                result.update({k: z[k] for k in z.files})
        return result

    yield get
    if job.poll() is None:
        job.kill()
        job.communicate()


@pytest.fixture(scope="module", autouse=True)
def _start_f32_early(request):
    if _wants_f32(request.session):
        request.getfixturevalue("f32_job")


def compare_piles(plastic_rig, f32_job, friction, rel_displacement=1e-2):
    """What f32 covers: every engine kernel (binning, neighbour list, pair and wall forces with
    the VQZ Newton solve at its f32 tolerance, the 3-D tangential rule, integration) compiles and
    runs with f32 fields, and a short dense run with plastic impacts and a wall stays within f32
    round-off of the same f64 run. It does not cover long runs (granular dynamics amplify any
    difference until trajectories decorrelate) nor what needs f64 (energy balances to 1e-6,
    momentum to round-off)."""
    ref = run_pile(plastic_rig, friction)
    tag = "friction" if friction else "frictionless"
    got = {k[len(tag) + 1:]: v for k, v in f32_job().items() if k.startswith(tag + "_")}
    x64, x32 = ref["x"], got["x"]
    moved = np.linalg.norm(x64 - pile_scene()[0], axis=1).max()
    dx = np.linalg.norm(x32 - x64, axis=1).max()
    size = 2 * BEAD_DOMAIN
    print(f"\n{tag}: Σ sampled contacts {ref['contacts']} (f64) {int(got['contacts'])} (f32); max displacement "
          f"{moved:.3e} m; max |x32 − x64| {dx:.3e} m = {dx / size:.2e} of the domain, {dx / moved:.2e} of the "
          f"displacement; non-finite f32 positions {int((~np.isfinite(x32)).any(1).sum())}")
    assert tuple(ref["err"]) == (0, 0) and tuple(got["err"]) == (0, 0)
    assert ref["contacts"] >= 200 and moved > 0.05 * R_BEAD
    assert np.all(np.isfinite(x32))
    # f32 resolves 6e-8 relative: 6e-10 m at the 0.01 m scale of the positions. The overlaps
    # (~1e-5 m) are differences of such numbers, so each force is ~1e-4 off, and the contacts
    # amplify that over the run. Positions within 1e-4 of the domain size (10 µm: the forces'
    # relative error; measured 9e-7 of it without friction) and, tighter, within 1e-2 of the
    # largest displacement (measured 5e-4).
    assert dx < 1e-4 * size
    assert dx < rel_displacement * moved


def test_f32_run_agrees_with_f64_frictionless(plastic_rig, f32_job):
    compare_piles(plastic_rig, f32_job, friction=False)


def test_f32_run_agrees_with_f64_with_friction(plastic_rig, f32_job):
    # With friction the stick/slip decision (|Q| against μP) and the reversal test of Algorithm 3.1
    # are discontinuous in the state: f32 rounding flips a few of them and the two runs part by
    # more than the smooth frictionless bound (measured 4e-2 of the displacement, 8e-5 of the
    # domain). The domain bound stays; the displacement bound is 1e-1 here.
    compare_piles(plastic_rig, f32_job, friction=True, rel_displacement=1e-1)


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--piles-f32":
        from epdem.kernels import runtime

        runtime.init(precision="f32", threads=1)
        rig = make_elastoplastic_rig()
        res = {}
        for friction in (False, True):
            tag = "friction" if friction else "frictionless"
            res.update({f"{tag}_{k}": v for k, v in run_pile(rig, friction).items()})
        np.savez(sys.argv[2], **res)
