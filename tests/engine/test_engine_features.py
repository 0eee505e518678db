"""Engine features beyond the basic pair/wall step: periodic boundaries, rolling resistance,
contact capacities per radius class, and the state export/import a resume is built on.

Scenes are built from plain dicts (epdem.scene.parse_scene) and run through epdem.runner.Simulation,
so the scene keys and the runner's wiring are tested with the kernels.
"""
import math

import numpy as np
import pytest

from epdem.runner import Simulation, energy_summary, slot_capacities
from epdem.scene import parse_scene

QUIET = dict(log=lambda *a: None)


def scene(**over):
    """A small scene of 3 mm spheres (E = 1e7, the LIGGGHTS reference material) without gravity."""
    d = dict(
        contact_model="hertz-mindlin", duration=1.0, gravity=[0, 0, 0],
        domain={"min": [-0.03, -0.03, -0.03], "max": [0.03, 0.03, 0.03]},
        materials={"m": dict(youngs_modulus=1.0e7, poisson_ratio=0.3, density=2500.0, friction=0.5,
                             restitution=0.9)},
        particles=[], record={"enabled": False},
    )
    d.update(over)
    return parse_scene(d)


def ball(x, v=(0, 0, 0), w=(0, 0, 0), r=1.5e-3):
    return dict(position=list(x), velocity=list(v), angular_velocity=list(w), radius=r, material="m")


# ----------------------------------------------------------------------------- start
@pytest.mark.parametrize("model", ["hertz-mindlin", "elastic"])
def test_initial_forces_advance_no_tangential_history(model):
    """load() evaluates the forces at t = 0 without a tangential increment (as LIGGGHTS' setup):
    a pair already overlapping and sliding at load keeps a zero tangential history (one step's
    slip would make it v_t dt), and a pair at rest gets, from the stepping kernel load()
    uses while nothing moves, the forces of the slip-0 kernel (two compilations of one law:
    round-off apart)."""
    r, overlap, v = 1.5e-3, 2.0e-5, 0.1
    apart = [ball((-2 * r, 0, 0)), ball((2 * r, 0, 0))]  # scenes refuse overlaps: load the engine directly
    eng = Simulation(scene(contact_model=model, particles=apart), **QUIET).engine
    x = np.array([[-r + 0.5 * overlap, 0, 0], [r - 0.5 * overlap, 0, 0]])
    for moving in (True, False):
        vel = np.array([[0, v, 0], [0, -v, 0]]) if moving else np.zeros((2, 3))
        eng.load(x, vel, np.zeros((2, 3)), np.full(2, r), [2500.0], np.zeros(2, np.int32), np.zeros(2, bool))
        owner, _partner, st, _rows = eng.contacts()
        assert owner.size == 1
        history = st["xi"] if model == "hertz-mindlin" else st["q"]
        assert np.all(history == 0.0)
        if not moving:
            f_load = eng.f.to_numpy()
            assert abs(f_load[0, 0]) > 0.0
            eng.compute_forces()
            np.testing.assert_allclose(eng.f.to_numpy(), f_load, rtol=1e-12, atol=0)


# ----------------------------------------------------------------------------- periodic
def test_collision_across_a_periodic_boundary_equals_one_inside():
    """Two head-on pairs, one colliding in the middle of a box periodic in x, one across its x
    faces: the minimum image makes them the same collision, so their rebound velocities agree to
    round-off (and the pair across the faces is not mistaken for one a box length apart)."""
    r, v, gap = 1.5e-3, 0.2, 0.2e-3
    half = r + 0.5 * gap
    parts = [ball((-half, -0.015, 0), (v, 0, 0)), ball((half, -0.015, 0), (-v, 0, 0)),
             ball((0.03 - half, 0.015, 0), (v, 0, 0)), ball((-0.03 + half, 0.015, 0), (-v, 0, 0))]
    s = scene(particles=parts, domain={"min": [-0.03, -0.03, -0.03], "max": [0.03, 0.03, 0.03],
                                       "periodic": [True, False, False]})
    sim = Simulation(s, **QUIET)
    steps = int(round(4.0 * gap / v / sim.plan.dt))  # approach, contact (≈ 0.1 ms), separation
    sim.advance(steps)
    vel = sim.engine.v.to_numpy()
    assert vel[0, 0] < 0 < vel[1, 0]                       # the inner pair rebounded
    assert vel[2, 0] < 0 < vel[3, 0]                       # and so did the pair across the faces
    np.testing.assert_allclose(vel[2:, 0], vel[:2, 0], rtol=1e-9, atol=1e-12 * v)
    x = sim.engine.x.to_numpy()
    assert np.all((x[:, 0] >= -0.03) & (x[:, 0] <= 0.03))  # wrapped back into the box at rebuilds


def test_periodic_crossing_wraps_and_counts_images():
    """A free sphere crossing the periodic x faces three times: it stays in the box, is never
    removed, and its unwrapped position (x + image·L) is x0 + v t."""
    v = 2.0
    s = scene(particles=[ball((0.0, 0.0, 0.0), (v, 0, 0))],
              domain={"min": [-0.03, -0.03, -0.03], "max": [0.03, 0.03, 0.03], "periodic": [True, False, False]})
    sim = Simulation(s, **QUIET)
    steps = int(round(3.2 * 0.06 / v / sim.plan.dt))
    for _ in range(8):
        sim.advance(steps // 8)
    e = sim.engine
    x, img = e.x.to_numpy()[0], e.image.to_numpy()[0]
    assert int(e.removed_count[None]) == 0
    assert -0.03 <= x[0] <= 0.03 and img[0] == 3
    assert x[0] + img[0] * 0.06 == pytest.approx(v * float(e.time[None]), rel=1e-9)


def test_momentum_is_conserved_in_a_fully_periodic_box():
    """A frictional, damped gas of 20 spheres in a box periodic on all three axes, three cells
    per axis (the smallest grid the wrap allows: every neighbour cell a distinct image): no
    walls, so the total momentum stays at its initial value to round-off while the contacts
    dissipate energy."""
    rng = np.random.default_rng(3)
    lo, hi = -0.00625, 0.00625
    sites = lo + (np.stack(np.meshgrid(*[np.arange(3)] * 3, indexing="ij"), -1).reshape(-1, 3) + 0.5) * (hi - lo) / 3
    pos = sites[rng.choice(len(sites), 20, replace=False)]
    vel = rng.normal(0.0, 0.3, (20, 3))
    parts = [ball(p, u, r=1.5e-3 * (0.9 + 0.2 * rng.random())) for p, u in zip(pos, vel)]
    s = scene(particles=parts, domain={"min": [lo] * 3, "max": [hi] * 3, "periodic": [True, True, True]})
    sim = Simulation(s, **QUIET)
    assert sim.engine.grid == (3, 3, 3)
    m = sim.engine.m.to_numpy()
    p0 = (m[:, None] * sim.engine.v.to_numpy()).sum(0)
    ke0 = sim.observe()["kinetic_translational"]
    sim.advance(3000)
    p1 = (m[:, None] * sim.engine.v.to_numpy()).sum(0)
    scale = float(np.sum(m * np.linalg.norm(vel, axis=1)))
    assert np.abs(p1 - p0).max() < 1e-12 * scale
    assert sim.observe()["kinetic_translational"] < 0.9 * ke0  # collisions happened
    assert int(sim.engine.removed_count[None]) == 0


def random_gas(rng, n, lo, hi, speed):
    """n random non-overlapping spheres (minimum image across the faces of [lo, hi]³) of radius
    1.2–1.8 mm, with random velocity directions and speeds: a third at rest, the rest spread over
    0 … speed (log-uniform down to speed/1000), so that the displacement budgets span their range."""
    pos, rad = [], []
    while len(pos) < n:
        p, r = rng.uniform(lo, hi, 3), 1.5e-3 * (0.8 + 0.4 * rng.random())
        d = np.asarray(pos).reshape(-1, 3) - p
        d -= (hi - lo) * np.round(d / (hi - lo))
        if np.all(np.linalg.norm(d, axis=1) > np.asarray(rad) + r):
            pos.append(p)
            rad.append(r)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    s = speed * 10.0 ** rng.uniform(-3.0, 0.0, n)
    s[rng.random(n) < 1 / 3] = 0.0
    return [ball(p, v=tuple(c), r=float(r)) for p, c, r in zip(pos, u * s[:, None], rad)]


def pairs_within(x, reach, box, periodic):
    """The pairs (i < j) whose minimum-image distance is below reach[i, j] (brute force)."""
    n = len(x)
    d = x[:, None, :] - x[None, :, :]
    for ax in range(3):
        if periodic[ax]:
            d[..., ax] -= box * np.round(d[..., ax] / box)
    i, j = np.nonzero((np.einsum("ijk,ijk->ij", d, d) < reach**2) & (np.arange(n)[:, None] < np.arange(n)[None, :]))
    return set(zip(i.tolist(), j.tolist()))


def row_pairs(e, touching_only=False):
    start, count, rows = e.row_start.to_numpy(), e.row_count.to_numpy(), e.rows.to_numpy()
    return [(a, int(rows["j"][start[a] + k])) for a in range(e.n) for k in range(count[a])
            if not touching_only or rows["touch"][start[a] + k] == 1]


@pytest.mark.parametrize("periodic", [(False, False, False), (True, True, True), (False, False, True)])
def test_neighbour_rows_are_exactly_the_pairs_within_reach(periodic):
    """The rebuild walks 9 columns of three z-cells (one range of the cell list each, two where a
    periodic z wraps): its rows must be exactly the pairs (i < j) whose minimum-image distance is
    below r_i + r_j + b_i + b_j, found here by brute force, on grids with 5 cells per axis (so a
    column's ends are clipped at the faces or wrapped across them). The displacement budgets are
    b_i = |v_i| · BUDGET_STEPS · dt within [BUDGET_FLOOR_FRACTION · skin/2, skin/2]."""
    from epdem.runner import BUDGET_FLOOR_FRACTION, BUDGET_STEPS

    lo, hi = -0.02, 0.02
    s = scene(particles=random_gas(np.random.default_rng(7), 1200, lo, hi, 2.0), dt=1.0e-5,
              domain={"min": [lo] * 3, "max": [hi] * 3, "periodic": list(periodic)})
    e = Simulation(s, **QUIET).engine
    assert min(e.grid) >= 4
    x, r, b, v = e.x.to_numpy(), e.r.to_numpy(), e.budget.to_numpy(), e.v.to_numpy()
    cap = 0.5 * e.skin
    want_b = np.clip(np.linalg.norm(v, axis=1) * BUDGET_STEPS * e.dt, BUDGET_FLOOR_FRACTION * cap, cap)
    np.testing.assert_allclose(b, want_b, rtol=1e-12, atol=0)
    assert (b == cap).sum() > 50 and (b == BUDGET_FLOOR_FRACTION * cap).sum() > 200  # both ends and between
    assert ((b > BUDGET_FLOOR_FRACTION * cap) & (b < cap)).sum() > 100
    want = pairs_within(x, r[:, None] + r[None, :] + b[:, None] + b[None, :], hi - lo, periodic)
    got = row_pairs(e)
    assert len(got) == len(set(got))  # no pair twice
    assert set(got) == want and len(want) > 100


@pytest.mark.parametrize("periodic", [(False, False, False), (True, True, True)])
def test_no_contact_is_missed_between_rebuilds(periodic):
    """With per-particle displacement budgets, every pair that overlaps after a step must have
    been a row since the last rebuild and be flagged touching: at each of 400 steps of a dense
    gas (speeds 0 … 3 m/s: collisions speed up spheres that were at rest, whose budget is the
    floor), the touching rows are exactly the overlapping pairs found by brute force, and no sphere
    has moved further than its budget."""
    lo, hi = -0.015, 0.015
    s = scene(particles=random_gas(np.random.default_rng(11), 500, lo, hi, 3.0), dt=1.0e-5,
              domain={"min": [lo] * 3, "max": [hi] * 3, "periodic": list(periodic)})
    sim = Simulation(s, **QUIET)
    e = sim.engine
    contacts, rebuilds0 = 0, e.rebuilds
    for _ in range(400):
        e.step(1)
        x, r = e.x.to_numpy(), e.r.to_numpy()
        gone = e.kind.to_numpy() == 0  # removed through a face (parked together outside)
        overlapping = {(i, j) for i, j in pairs_within(x, r[:, None] + r[None, :], hi - lo, periodic)
                       if not (gone[i] or gone[j])}
        assert set(row_pairs(e, touching_only=True)) == overlapping
        # what makes it so: no sphere has moved further than its budget since the last rebuild
        moved = np.linalg.norm(x - e.x_ref.to_numpy(), axis=1)
        assert np.all(moved[~gone] <= e.budget.to_numpy()[~gone] * (1 + 1e-12))
        contacts += len(overlapping)
    print(f"\n{e.rebuilds - rebuilds0} rebuilds, {contacts} contact-steps in 400 steps")
    assert e.rebuilds - rebuilds0 >= 20 and contacts > 2000


@pytest.mark.parametrize("periodic", [(False, False, False), (True, True, True)])
def test_steps_launched_in_compute_graphs_are_the_steps_launched_one_by_one(periodic, monkeypatch):
    """A parallel engine launches the steps of one step(n) call in compute graphs of up to
    GRAPH_STEPS stepping kernels, and a kernel after one that calls for a rebuild does nothing
    until the host has rebuilt: the same run as n calls of step(1), which launch each step alone
    and decide on a rebuild after each — the same clock to the bit (a kernel that did nothing has
    not advanced it), the same rebuilds, and positions within round-off (with several threads
    the order of a sphere's partner sums may differ: ~1e-18 m per step, here below 1e-13 m)."""
    import epdem.kernels.dem as dem

    monkeypatch.setattr(dem, "SERIAL_STEPS_MAX_N", 0)  # 500 spheres would step serially
    lo, hi = -0.015, 0.015
    s = scene(particles=random_gas(np.random.default_rng(5), 500, lo, hi, 3.0), dt=1.0e-5,
              domain={"min": [lo] * 3, "max": [hi] * 3, "periodic": list(periodic)})
    graphs, single = Simulation(s, **QUIET).engine, Simulation(s, **QUIET).engine
    assert not graphs.serial and not single.serial
    rebuilds0 = graphs.rebuilds
    for k in (1, 2, 9, 40, 150):  # no graph, graphs of 1 and 8, and of fewer at a call's end
        graphs.step(k)
        for _ in range(k):
            single.step(1)
        assert graphs.time[None] == single.time[None]
        assert graphs.rebuilds == single.rebuilds
        np.testing.assert_allclose(graphs.x.to_numpy(), single.x.to_numpy(), rtol=0, atol=1e-12)
    assert graphs.time[None] == pytest.approx(202 * 1.0e-5, rel=1e-12)
    print(f"\n{graphs.rebuilds - rebuilds0} rebuilds in 202 steps")
    assert graphs.rebuilds - rebuilds0 >= 10  # rebuilds fell inside the graphs


def test_a_call_cut_short_with_a_rebuild_due_rebuilds_before_the_next_forces(monkeypatch):
    """A step(n) call cut short (an interrupt) after a compute graph that set the rebuild bit and
    before the rebuild leaves the bit set, and the stepping kernels do nothing while it is: the
    next call must rebuild before its forces, even where no particle is over its budget any more
    (one may have moved back), and not count a kernel that did nothing as a step. Against a twin
    engine that was never cut short: the same velocities to round-off (without the rebuild, the
    closing half-kick of gravity alone, 4.9e-5 m/s, would be missing)."""
    import epdem.kernels.dem as dem

    monkeypatch.setattr(dem, "SERIAL_STEPS_MAX_N", 0)
    lo, hi = -0.015, 0.015
    s = scene(particles=random_gas(np.random.default_rng(3), 300, lo, hi, 1.0), dt=1.0e-5, gravity=[0, 0, -9.81],
              domain={"min": [lo] * 3, "max": [hi] * 3})
    cut, twin = Simulation(s, **QUIET).engine, Simulation(s, **QUIET).engine
    cut.step(5)
    twin.step(5)
    cut.progress[None] = cut.progress[None] | 1  # what the cut-short call left
    rebuilds = cut.rebuilds
    cut.step(1)
    twin.step(1)
    assert cut.rebuilds == rebuilds + 1
    assert cut.time[None] == twin.time[None]
    np.testing.assert_allclose(cut.v.to_numpy(), twin.v.to_numpy(), rtol=0, atol=1e-12)


# ----------------------------------------------------------------------------- rolling
def rolling_scene(law, mu_r, tilt=0.0, v0=0.0):
    """A sphere resting on a rigid floor (at its static overlap), rolling without slip at v0 along x,
    with gravity tilted by `tilt` towards +x."""
    r, rho, g = 1.5e-3, 2500.0, 9.81
    m = rho * 4.0 / 3.0 * math.pi * r**3
    e_star = 1.0e7 / (1.0 - 0.3**2)
    delta = (3.0 * m * g * math.cos(tilt) / (4.0 * e_star * math.sqrt(r))) ** (2.0 / 3.0)
    mats = {"m": dict(youngs_modulus=1.0e7, poisson_ratio=0.3, density=rho, friction=0.9, restitution=0.3,
                      rolling_friction=mu_r)}
    return scene(materials=mats, rolling_resistance=law, gravity=[g * math.sin(tilt), 0, -g * math.cos(tilt)],
                 domain={"min": [-0.05, -0.01, -0.01], "max": [0.05, 0.01, 0.01]},
                 particles=[ball((0.0, 0.0, r - delta), (v0, 0, 0), (0, v0 / r, 0))],
                 walls=[{"type": "plane", "material": "rigid", "point": [0, 0, 0], "normal": [0, 0, 1]}])


@pytest.mark.parametrize("law", ["spring", "constant"])
def test_rolling_resistance_stops_a_rolling_sphere_where_theory_says(law):
    """A sphere rolling without slip against a resisting torque μ_r R m g decelerates at
    a = μ_r g / (1 + I/(m R²)) = μ_r g / 1.4 and stops after v0² / 2a (Ai et al. 2011, §2). Both
    laws reach the limit torque almost at once (the spring's elastic range, μ_r R P / k_r ≈ 3e-3 rad,
    is 3e-4 of the 9.5 rad the sphere rolls), so the distance agrees within 2 %; the energy ledger
    closes."""
    mu_r, v0, g = 0.05, 0.1, 9.81
    sim = Simulation(rolling_scene(law, mu_r, v0=v0), **QUIET)
    a = mu_r * g / 1.4
    sim.advance(int(1.3 * v0 / a / sim.plan.dt))
    x = float(sim.engine.x.to_numpy()[0, 0])
    assert x == pytest.approx(v0**2 / (2.0 * a), rel=0.02)
    obs = sim.observe()
    ke0 = sim.initial["kinetic_translational"] + sim.initial["kinetic_rotational"]
    assert obs["kinetic_translational"] + obs["kinetic_rotational"] < 1e-3 * ke0
    assert obs["work_rolling"] == pytest.approx(ke0, rel=0.02)  # pure rolling: friction does no work
    assert abs(energy_summary(sim.initial, obs)["balance_error"]) < 1e-3


def test_rolling_spring_holds_a_sphere_on_a_slope_below_the_limit():
    """Static rolling friction: on a slope with tan θ < μ_r the spring torque balances the
    friction force's moment (m g sin θ R ≤ μ_r R m g cos θ) and the sphere stays put: released
    from rest it swings on the rolling spring (damped) about the static rotation
    θ_s = m g sin θ R / k_r (k_r = 2.25 · 2E*a · μ_r² R², Ai et al. eq. 14), so it never rolls
    further than 2 θ_s R, the undamped overshoot.
    With tan θ > μ_r, rolling at v0 (so that the friction spring's ringing never reverses the
    spin and unloads the rolling spring), it speeds up at a = g (sin θ − μ_r cos θ) / 1.4."""
    mu_r, r, g = 0.05, 1.5e-3, 9.81
    tilt = math.atan(0.5 * mu_r)
    held = Simulation(rolling_scene("spring", mu_r, tilt=tilt), **QUIET)
    m = float(held.engine.m.to_numpy()[0])
    e_star = 1.0e7 / (1.0 - 0.3**2)
    p = m * g * math.cos(tilt)
    a_c = (3.0 * p * r / (4.0 * e_star)) ** (1.0 / 3.0)
    k_r = 2.25 * 2.0 * e_star * a_c * mu_r**2 * r**2
    theta_s = m * g * math.sin(tilt) * r / k_r
    steps = int(0.05 / held.plan.dt)
    for _ in range(4):
        held.advance(steps // 4)
        assert abs(float(held.engine.x.to_numpy()[0, 0])) < 2.05 * theta_s * r
    tilt = math.atan(2.0 * mu_r)
    v0 = 0.02
    rolls = Simulation(rolling_scene("spring", mu_r, tilt=tilt, v0=v0), **QUIET)
    rolls.advance(steps)
    t = float(rolls.engine.time[None])
    a = 9.81 * (math.sin(tilt) - mu_r * math.cos(tilt)) / 1.4
    assert float(rolls.engine.v.to_numpy()[0, 0]) - v0 == pytest.approx(a * t, rel=0.01)


def test_rolling_law_is_compiled_only_when_a_pair_has_rolling_friction():
    sim = Simulation(rolling_scene("spring", 0.0), **QUIET)
    assert sim.model.cfg.rolling == "none" and "m_roll" not in sim.model.state_fields


# ----------------------------------------------------------------------------- capacities
def test_auto_contact_slots_follow_the_radius():
    """(2π/√3)((R + r)/r)²: 15 slots for equal spheres (≥ the kissing number 12), hundreds for a
    sphere ten times larger than the smallest; neighbour slots bound the candidates in the skin."""
    k, m = slot_capacities([1.0, 1.0, 10.0], None, skin=2.0)
    assert k[0] == 15 and k[2] == math.ceil(2 * math.pi / math.sqrt(3) * 121)
    assert m[0] >= 32 and m[2] > k[2]
    k, m = slot_capacities([1.0, 10.0], 20, skin=2.0)
    assert list(k) == [20, 20] and list(m) == [80, 80]


def fibonacci_shell(count):
    i = np.arange(count) + 0.5
    phi = np.arccos(1.0 - 2.0 * i / count)
    theta = math.pi * (1.0 + 5.0**0.5) * i
    return np.column_stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)])


def big_sphere_scene(contact_slots):
    """A sphere of radius 10 r at index 0 with 250 spheres of radius r resting on it, pressed
    in by a small overlap (a pair is stored by its lower index: all 250 contacts are row 0's)."""
    r, big = 0.5e-3, 5.0e-3
    dirs = fibonacci_shell(250)
    d = dirs[:, None, :] - dirs[None, :, :]
    assert np.sqrt((d**2).sum(-1) + np.eye(250) * 9).min() * (big + r) > 2 * r  # the beads don't overlap
    # 0.1 µm apart, falling in at 1 cm/s: all 250 touch within a few steps
    parts = [ball((0, 0, 0), r=big)] + [ball(p * (big + r + 1e-7), -0.01 * p, r=r) for p in dirs]
    over = {} if contact_slots is None else {"contact_slots": contact_slots}
    return scene(particles=parts, **over)


def test_a_large_sphere_among_small_ones_fits_with_auto_slots_and_overflow_is_an_error():
    sim = Simulation(big_sphere_scene(None), **QUIET)
    steps = math.ceil(2e-7 / 0.01 / sim.plan.dt)
    sim.advance(steps)
    assert sim.observe()["max_contacts_per_particle"] == 250
    from epdem.errors import UserError

    # 100 slots (and 400 neighbour slots: the 250 candidates fit) are too few for 250 contacts
    small = Simulation(big_sphere_scene(100), **QUIET)
    with pytest.raises(UserError, match=r"particle 0 \(radius 0.005 m\) needs more than its 100 contact slots"):
        small.advance(steps)


# ----------------------------------------------------------------------------- branch census
def test_branch_census_counts_each_contact_step_by_branch():
    """DEMEngine(branch_census=True) counts one entry per contact and step, at [normal branch,
    tangential branch]. A head-on impact of two spheres above yield is counted once for each step
    they overlap: on the virgin curve, elastic then plastic (P passes P_Y), on the unloading curve,
    and, once P has fallen to 0 at the permanent overlap δ_p > 0 while they still overlap, below it,
    where the tangential state is reset (T_RESET). The tangential increments are round-off (the
    normal is not exactly the x axis after √ and ÷), which is enough to start Algorithm 3.1; its
    first test is the sign of ΔP, so every step while P rises is a ΔP > 0 line (or T_NONE before
    the first increment) and every step while P falls a ΔP < 0 line (``tangential_history:
    algorithm-3.1``; the default slip profile has one code, T_PROFILE, counted the same way)."""
    from epdem.kernels import normal_laws as nl
    from epdem.kernels import tangential_laws as tl

    r, v = 1.5e-3, 0.5
    mats = {"m": dict(youngs_modulus=1.0e7, poisson_ratio=0.3, density=2500.0, friction=0.5,
                      yield_stress=2.0e5)}
    pair = [ball((-r - 2e-5, 0, 0), (v, 0, 0)), ball((r + 2e-5, 0, 0), (-v, 0, 0))]
    eng = Simulation(scene(contact_model="elastoplastic", tangential_history="algorithm-3.1", materials=mats,
                           particles=pair), branch_census=True, **QUIET).engine
    touching, overlap = 0, -1.0
    for _ in range(20000):
        eng.step()
        x = eng.x.to_numpy()
        overlap = 2 * r - np.linalg.norm(x[0] - x[1])
        if overlap > 0:
            touching += 1
        elif touching:
            break
    assert touching > 0 and overlap <= 0
    counts = eng.branch_census()
    assert counts.sum() == touching
    by_normal = counts.sum(axis=1)
    for branch in (nl.N_ELASTIC_VIRGIN, nl.N_PLASTIC_VIRGIN, nl.N_UNLOADING, nl.N_BELOW_PERMANENT):
        assert by_normal[branch] > 0, branch
    assert counts[nl.N_BELOW_PERMANENT, tl.T_RESET] == by_normal[nl.N_BELOW_PERMANENT]
    p_rising = {tl.T_NONE, tl.T_PINC_INC, tl.T_PINC_INC_NS, tl.T_PINC_DEC, tl.T_PINC_DEC_NS}
    p_falling = {tl.T_NONE, tl.T_PDEC_INC, tl.T_PDEC_DEC_1, tl.T_PDEC_DEC_2, tl.T_PDEC_DEC_3A, tl.T_PDEC_DEC_3B}
    for normal, allowed in ((nl.N_ELASTIC_VIRGIN, p_rising), (nl.N_PLASTIC_VIRGIN, p_rising),
                            (nl.N_UNLOADING, p_falling)):
        lines = {int(code) % tl.T_SLIDING for code in np.flatnonzero(counts[normal])}
        assert lines <= allowed, (normal, lines)
    assert eng.branch_census().sum() == 0  # read with reset (the default)


# ----------------------------------------------------------------------------- export / import
@pytest.mark.slow
def test_state_export_import_continues_the_run():
    """Run a damped, frictional, elasto-plastic pile as it lands, export, import into a fresh
    engine and run on: the result is the uninterrupted run's bit for bit over 400 steps. An
    import rebuilds the neighbour list (new row order, new displacement budgets), which changes
    the order of the force sums; the uninterrupted run rebuilds at the same moment, so any
    difference left is state the export lost (without that rebuild the two runs part at
    round-off after ~120 steps and a granular flow amplifies it)."""
    rng = np.random.default_rng(7)
    pos = np.stack(np.meshgrid(*[np.linspace(-0.006, 0.006, 4)] * 2, np.linspace(0.002, 0.02, 6),
                               indexing="ij"), -1).reshape(-1, 3) + rng.normal(0, 1e-4, (96, 3))
    mats = {"m": dict(youngs_modulus=1.0e7, poisson_ratio=0.3, density=2500.0, friction=0.5,
                      yield_stress=2.0e5)}
    d = dict(contact_model="elastoplastic", gravity=[0, 0, -9.81], materials=mats, normal_damping=0.1,
             particles=[ball(p, rng.normal(0, 0.05, 3)) for p in pos],
             walls=[{"type": "plane", "material": "rigid", "point": p, "normal": nrm}
                    for p, nrm in [([0, 0, 0], [0, 0, 1]), ([-0.008, 0, 0], [1, 0, 0]), ([0.008, 0, 0], [-1, 0, 0]),
                                   ([0, -0.008, 0], [0, 1, 0]), ([0, 0.008, 0], [0, -1, 0])]])
    a = Simulation(scene(**d), **QUIET)
    a.advance(int(0.08 / a.plan.dt))  # the pile lands (a 2 cm fall takes 0.064 s)
    saved = a.engine.export_state()
    a.engine.rebuild()
    a.advance(400)
    b = Simulation(scene(**d), **QUIET)
    b.engine.import_state(saved)
    b.advance(400)
    assert b.observe()["contacts"] == a.observe()["contacts"] > 50
    np.testing.assert_array_equal(b.engine.x.to_numpy(), a.engine.x.to_numpy())
    np.testing.assert_array_equal(b.engine.w.to_numpy(), a.engine.w.to_numpy())
    assert b.observe()["total"] == a.observe()["total"]


def test_one_material_skips_the_material_lookup_and_two_materials_use_it():
    """With one material the kernels read the pair constants without looking up either particle's
    material (a compile-time branch); with two the constants come from the lookup. Two materials
    with the same properties must give the single-material run bit for bit (pair and wall
    contacts of a frictional elasto-plastic pile landing in a box; 96 spheres: one thread), and
    a second material twice as stiff must change it."""
    rng = np.random.default_rng(11)
    pos = np.stack(np.meshgrid(*[np.linspace(-0.006, 0.006, 4)] * 2, np.linspace(0.002, 0.02, 6),
                               indexing="ij"), -1).reshape(-1, 3) + rng.normal(0, 1e-4, (96, 3))
    props = dict(youngs_modulus=1.0e7, poisson_ratio=0.3, density=2500.0, friction=0.5, yield_stress=2.0e5)
    walls = [{"type": "plane", "material": "rigid", "point": p, "normal": nrm}
             for p, nrm in [([0, 0, 0], [0, 0, 1]), ([-0.008, 0, 0], [1, 0, 0]), ([0.008, 0, 0], [-1, 0, 0]),
                            ([0, -0.008, 0], [0, 1, 0]), ([0, 0.008, 0], [0, -1, 0])]]
    runs = []
    for names, stiffer in ((["m"], 1.0), (["m", "m2"], 1.0), (["m", "m2"], 2.0)):
        particles = [dict(ball(p), material=names[k % len(names)]) for k, p in enumerate(pos)]
        pairs = [{"materials": names, "friction": props["friction"]}] if len(names) > 1 else []
        materials = {nm: dict(props) for nm in names}
        materials[names[-1]]["youngs_modulus"] *= stiffer
        sim = Simulation(scene(contact_model="elastoplastic", gravity=[0, 0, -9.81], walls=walls, pairs=pairs,
                               materials=materials, particles=particles), **QUIET)
        assert sim.engine.n_materials == len(names)
        sim.advance(int(0.08 / sim.plan.dt))  # the pile lands (a 2 cm fall takes 0.064 s)
        runs.append((sim.observe()["contacts"], sim.engine.x.to_numpy(), sim.engine.w.to_numpy()))
    # dozens of pair contacts use the lookup; how many at 0.08 s is chaotic (52, then 50 when the
    # serial kernel's compiler settings changed its round-off), so the floor is not the count
    assert runs[0][0] == runs[1][0] >= 40
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    np.testing.assert_array_equal(runs[0][2], runs[1][2])
    assert np.abs(runs[2][1] - runs[0][1]).max() > 1e-3 * 1.5e-3  # the lookup reads the second material
