"""Scene → what the engine is built from, decided once: the materials and their Kogut–Etsion
calibrations, the time step, the pair and wall constant tables, the storage order and the slot
capacities (epdem.simulation.Simulation builds its engine from these)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from epdem.kernels.laws.registry import contact_time

from . import materials as M
from .errors import UserError

CONTACT_TIME_STEPS = 40    # dt = t_c / 40: a normal contact in ≥ 40 steps, the 1.7× faster tangential mode in ≥ 24
RAYLEIGH_FRACTION = 0.2    # and dt ≤ 0.2 T_R
DT_REFUSE_FACTOR = 10.0    # an explicit dt above 10× the stability bound is refused (it would blow up)
SKIN_FRACTION = 0.4        # the largest pair skin, 0.4 r_max: a particle's displacement budget is ≤ 0.2 r_max
BUDGET_STEPS = 60          # each rebuild gives a particle a budget for 60 steps at its speed then,
BUDGET_FLOOR_FRACTION = 0.01  # but at least 1 % of the largest (docs/engine.md, "Neighbour search")
SHELL_COVERING = 2.0 * math.pi / math.sqrt(3.0)  # caps of hexagonally packed discs on a sphere
KEPLER_DENSITY = math.pi / math.sqrt(18.0)       # densest packing of equal spheres
NEIGHBOUR_PER_CONTACT_SLOT = 4  # an explicit contact_slots K gives max(32, 4K) neighbour slots
MIN_NEIGHBOUR_SLOTS = 32

SORT_MIN_PARTICLES = 1024  # smaller scenes keep engine index = scene id (cache-resident anyway)


def spatial_order(position, domain_min, cell) -> np.ndarray:
    """The order in which the engine stores the particles: by neighbour-search cell (z, then y,
    then x), so that particles close in space are close in memory. The scene's order is often
    random (a generator's, a packing file's); on the 15,000-sphere LIGGGHTS hopper the stored
    order made the step 1.5× faster (benchmarks in docs/performance.md). Below
    SORT_MIN_PARTICLES the scene order is kept."""
    n = len(position)
    if n < SORT_MIN_PARTICLES:
        return np.arange(n)
    c = np.floor((np.asarray(position) - domain_min) / cell).astype(np.int64)
    return np.lexsort((c[:, 0], c[:, 1], c[:, 2])).astype(np.int64)


def neighbour_list(r_max: float) -> dict:
    """DEMEngine's neighbour-list arguments: the largest pair skin and the displacement budgets
    (docs/engine.md, "Neighbour search")."""
    skin = SKIN_FRACTION * r_max
    return dict(skin=skin, budget_steps=BUDGET_STEPS, budget_floor=0.5 * skin * BUDGET_FLOOR_FRACTION)


def slot_capacities(radius, contact_slots: int | None, skin: float) -> tuple[np.ndarray, np.ndarray]:
    """Contact-history and neighbour slots per particle.

    contact_slots given: that many for every particle, and max(32, 4 K) neighbour slots.
    auto (None): from each radius R and the smallest radius r of the scene —
    * contacts: the spheres of radius r touching a sphere of radius R have their centres on
      the shell of radius R + r, at least 2r apart; covering that shell hexagonally with their
      cross-sections bounds their number by (2π/√3)((R + r)/r)² (14.5 for R = r, against the
      kissing number 12; hundreds for a sphere ten times larger);
    * neighbour candidates (centres within R + r + skin): spheres that lie inside the ball of
      radius R + 2r + skin and outside the central sphere, at most the Kepler density
      π/√18 of that shell's volume, counted in spheres of radius r (at least 32).
    """
    radius = np.asarray(radius, float)
    if contact_slots is not None:
        k = np.full(radius.shape, int(contact_slots))
        return k, np.maximum(MIN_NEIGHBOUR_SLOTS, NEIGHBOUR_PER_CONTACT_SLOT * k)
    r = float(radius.min())
    k = np.ceil(SHELL_COVERING * ((radius + r) / r) ** 2).astype(np.int64)
    shell = (radius + 2.0 * r + skin) ** 3 - radius**3
    m = np.ceil(KEPLER_DENSITY * shell / r**3).astype(np.int64)
    return k, np.maximum(MIN_NEIGHBOUR_SLOTS, m)


def scene_materials(scene) -> dict:
    """The scene's materials as epdem.materials.Material, by name."""
    return {name: _material(scene.materials[name]) for name in scene.material_names}


def _material(mspec) -> M.Material:
    return M.Material(youngs_modulus=mspec.youngs_modulus, poisson_ratio=mspec.poisson_ratio,
                      friction=mspec.friction, density=mspec.density, restitution=mspec.restitution,
                      yield_stress=mspec.yield_stress, ca_hat=mspec.ca_hat, kc_hat=mspec.kc_hat,
                      normal_stiffness=mspec.normal_stiffness, tangential_stiffness=mspec.tangential_stiffness)


#: The exact constant of the Hertz contact time: C = 2 I (15/16)^{2/5} with
#: I = ∫₀¹ (1 − x^{5/2})^{-1/2} dx = (2/5) B(2/5, 1/2), so C = 2.8683 (2.87 is the rounded value usually quoted).
HERTZ_TC_EXACT = 2.0 * 0.4 * math.gamma(0.4) * math.gamma(0.5) / math.gamma(0.9) * (15.0 / 16.0) ** 0.4


def hertz_contact_time(m_star, r_star, e_star, v, c=2.87):
    """The Hertz contact time t_c = c (m*² / (R* E*² v))^{1/5} (c = 2.87 rounded, HERTZ_TC_EXACT exactly)."""
    return c * (m_star**2 / (r_star * e_star**2 * v)) ** 0.2


def rayleigh_time(r, density, shear_modulus, nu):
    """T_R = π R √(ρ/G) / (0.1631 ν + 0.8766)."""
    return math.pi * r * math.sqrt(density / shear_modulus) / (0.1631 * nu + 0.8766)


def expected_speed(scene) -> tuple[float, str]:
    """The largest impact speed the auto dt must resolve, and where it comes from."""
    if scene.max_speed:
        return scene.max_speed, "scene key max_speed"
    # poured particles carry their inlet velocity in scene.particles.velocity
    v0 = float(np.max(np.linalg.norm(scene.particles.velocity, axis=1))) if len(scene.particles.radius) else 0.0
    g = float(np.linalg.norm(scene.gravity))
    # the largest extent of the domain, whatever the direction of gravity (a tilted chute's): a bound
    height = float(np.max(scene.domain_max - scene.domain_min))
    v = math.sqrt(v0 * v0 + 2.0 * g * height)
    what = "initial or inlet speed" if scene.pours else "initial speed"
    return max(v, 1e-3), f"{what} {v0:.3g} m/s + free fall over the domain's largest extent {height:.3g} m"


@dataclass
class Plan:
    dt: float
    dt_auto: float
    dt_bound: float
    speed: float
    speed_source: str
    notes: list = field(default_factory=list)


def plan_time_step(scene, mats: dict, dt_override=None) -> Plan:
    """dt = dt_safety × min(t_c/40, 0.2 T_R) over the scene's materials and sizes.

    t_c at the expected speed for the smallest particle (both Hertz and, for the
    elasto-plastic model, the stiffer unloading branch are covered by the 40-step
    margin; the tangential mode is ≈1.7× faster, so it still gets ≈24 steps); the linear laws'
    t_c is their own (epdem.kernels.laws: each normal law's contact_time)."""
    speed, source = expected_speed(scene)
    r_min = float(np.min(scene.particles.radius))
    best = math.inf
    for idx, name in enumerate(scene.material_names):
        used = np.any(scene.particles.material_index == idx)
        if not used:
            continue
        mat = mats[name]
        m = mat.density * 4.0 / 3.0 * math.pi * r_min**3
        e_star = M.effective_modulus(mat, None)  # a rigid wall is the stiffest partner
        t_c = contact_time(scene.contact_model, mat, m, hertz_contact_time(m, r_min, e_star, speed))
        t_r = rayleigh_time(r_min, mat.density, mat.shear_modulus, mat.poisson_ratio)
        best = min(best, t_c / CONTACT_TIME_STEPS, RAYLEIGH_FRACTION * t_r)
    dt_auto = best * scene.dt_safety
    dt = dt_auto
    notes = [f"auto dt = {dt_auto:.3e} s = {scene.dt_safety:g} × min(t_c/{CONTACT_TIME_STEPS}, "
             f"{RAYLEIGH_FRACTION} T_R), speed {speed:.3g} m/s from {source}"]
    chosen = dt_override if dt_override is not None else (scene.dt if scene.dt != "auto" else None)
    if chosen is not None:
        dt = float(chosen)
        if dt > dt_auto / scene.dt_safety:
            notes.append(f"warning: dt = {dt:.3e} s exceeds the stability bound {dt_auto / scene.dt_safety:.3e} s")
    return Plan(dt=dt, dt_auto=dt_auto, dt_bound=dt_auto / scene.dt_safety, speed=speed, speed_source=source,
                notes=notes)


def refuse_unstable_dt(plan: Plan) -> None:
    """An explicit dt far above the stability bound would blow up: refused before any output opens."""
    if plan.dt > DT_REFUSE_FACTOR * plan.dt_bound:
        raise UserError(f"dt = {plan.dt:.3e} s is {plan.dt / plan.dt_bound:.3g}× the stability bound "
                        f"{plan.dt_bound:.3e} s (min(t_c/{CONTACT_TIME_STEPS}, {RAYLEIGH_FRACTION} T_R)) "
                        f"and would blow up: use dt ≤ {plan.dt_bound:.3e} s or dt: auto (drop --dt)")


def init_runtime(arch: str, precision: str, threads) -> None:
    """Start Taichi on the chosen backend; a backend this machine lacks is a one-line error."""
    from epdem.kernels import runtime
    try:
        runtime.init(arch=arch, precision=precision, threads=threads)
    except (RuntimeError, ValueError) as exc:  # a backend this machine lacks, vulkan without f64
        fix = "" if "precision" in str(exc) else " (run with --arch cpu)"
        raise UserError(f"--arch {arch}: {exc}{fix}") from None


def contact_model(scene, mats: dict, precision: str, ledger: bool):
    """The compiled contact model: the scene's law with only the terms its materials need."""
    from epdem.kernels.contact_model import ContactModel, ModelConfig
    friction = any(m.friction > 0 for m in mats.values()) or any(p.friction > 0 for p in scene.pairs.values())
    names = scene.material_names
    wall_materials = ["rigid" if w.material == "rigid" else w.material for w in scene.walls]
    rolling = any(scene.contact_props(a, b).rolling_friction > 0 for a in names for b in names + wall_materials)
    cfg = ModelConfig.for_model(scene.contact_model, friction=friction,
                                viscous_damping=scene.normal_damping > 0,
                                rolling=scene.rolling_resistance if rolling else "none",
                                normal_unloading=scene.normal_unloading,
                                tangential_history=scene.tangential_history)
    return ContactModel(cfg, precision, ledger=ledger)


class Calibrations:
    """The plastic coefficients of each material pair, fitted once and printed once per pair."""

    def __init__(self, scene, mats: dict, log=print):
        self.scene, self.materials, self.log = scene, mats, log
        self.fitted = {}

    def plastic(self, name: str, other: str, r_star: float) -> M.Material:
        """Material `name` with its plastic coefficients for contacts with `other` (a material
        name or "rigid"): as given in the scene, or fitted to Kogut–Etsion for this pair's E*
        and a typical R* over 1.5–200 P_Y (C_a σ_Y R* and K_c σ_Y R*² depend on E*/σ_Y, so a
        wall contact gets its own fit)."""
        mat = self.materials[name]
        if self.scene.contact_model != "elastoplastic" or (mat.ca_hat is not None and mat.kc_hat is not None):
            return mat
        if mat.yield_stress is None:
            raise UserError(f"materials.{name}.yield_stress: required by the elastoplastic model")
        key = (name, other)
        if key not in self.fitted:
            from . import calibration
            partner = None if other == "rigid" else self.materials[other]
            e_star = M.effective_modulus(mat, partner)
            sigma_y = M.pair_yield_stress(mat, partner)
            p_y = M.yield_force(e_star, r_star, sigma_y)
            lo, hi = 1.5 * p_y, 200.0 * p_y
            cal = calibration.calibrate(e_star, r_star, mat.poisson_ratio, sigma_y, lo, hi)
            self.log(f"{name}–{other}: Kogut–Etsion calibration over {lo:.3g}–{hi:.3g} N (R* = {r_star:.3g} m): "
                     f"C_a σ_Y R* = {cal.ca_hat:.4g}, K_c σ_Y R*² = {cal.kc_hat:.4g} (rms {100 * cal.rms_error:.1f} %)")
            self.fitted[key] = M.Material(**{**mat.__dict__, "ca_hat": cal.ca_hat, "kc_hat": cal.kc_hat})
        return self.fitted[key]


def pair_table(scene, mats: dict, cal: Calibrations) -> dict:
    """The pair constants of every (material a, material b), at R* of a typical pair (r_mean / 2)."""
    r_mean = float(np.mean(scene.particles.radius))
    names = scene.material_names
    table = {}
    for a, na in enumerate(names):
        for b, nb in enumerate(names):
            pair = scene.pairs.get(frozenset((na, nb)))
            table[(a, b)] = M.pair_constants(
                scene.contact_model, cal.plastic(na, nb, r_mean / 2.0), mats[nb],
                friction=None if pair is None else pair.friction,
                restitution=None if pair is None else pair.restitution,
                normal_damping=scene.normal_damping,
                rolling_friction=scene.contact_props(na, nb).rolling_friction, where=f"materials.{na}")
    return table


def wall_dict(wspec) -> dict:
    """A wall as the engine takes it: its geometry, its type and a non-zero velocity."""
    geom = dict(wspec.geometry)
    geom["type"] = wspec.type
    if wspec.velocity is not None and any(wspec.velocity):
        geom["velocity"] = tuple(wspec.velocity)
    return geom


def wall_table(scene, mats: dict, cal: Calibrations) -> dict:
    """The constants of every (material a, wall w), at R* = r_mean (a sphere on a flat wall)."""
    r_mean = float(np.mean(scene.particles.radius))
    table = {}
    for wi, wspec in enumerate(scene.walls):
        for a, na in enumerate(scene.material_names):
            other = None if wspec.material == "rigid" else mats[wspec.material]
            pair = None if wspec.material == "rigid" else scene.pairs.get(frozenset((na, wspec.material)))
            table[(a, wi)] = M.pair_constants(
                scene.contact_model, cal.plastic(na, wspec.material, r_mean), other,
                friction=None if pair is None else pair.friction,
                restitution=None if pair is None else pair.restitution,
                normal_damping=scene.normal_damping,
                rolling_friction=scene.contact_props(na, wspec.material).rolling_friction, where=f"walls.{wi}")
    return table


@dataclass
class Layout:
    """Where each particle lives in the engine and how much room it gets: engine index e holds
    the scene's particle order[e], rank maps a scene id to its index."""
    order: np.ndarray
    rank: np.ndarray
    contact_slots: np.ndarray   # per engine index
    neighbour_slots: np.ndarray
    neighbours: dict            # DEMEngine's neighbour-list arguments
    r_max: float


def layout(scene) -> Layout:
    parts = scene.particles
    r_max = float(np.max(parts.radius))
    neighbours = neighbour_list(r_max)
    contact_slots, neighbour_slots = slot_capacities(parts.radius, scene.contact_slots, neighbours["skin"])
    order = spatial_order(parts.position, scene.domain_min, 2.0 * r_max + neighbours["skin"])
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return Layout(order=order, rank=rank, contact_slots=contact_slots[order], neighbour_slots=neighbour_slots[order],
                  neighbours=neighbours, r_max=r_max)


def tracked_code(lay: Layout, wall_index: dict, i: int, j) -> tuple[int, int]:
    """A tracked contact (scene ids) as the engine stores it: (lower engine index, higher)
    for a pair, (i, −1 − wall index) for a wall named j."""
    ei = int(lay.rank[int(i)])
    if isinstance(j, str):
        return ei, -1 - wall_index[j]
    ej = int(lay.rank[int(j)])
    return min(ei, ej), max(ei, ej)


def log_domain(scene, log) -> None:
    if scene.domain_auto:
        log("domain: auto = [" + ", ".join(f"{x:.4g}" for x in scene.domain_min) + "] to ["
            + ", ".join(f"{x:.4g}" for x in scene.domain_max) + "] m (particles, inlets and walls with a "
            "margin of two diameters; particles leaving it are removed)")
