"""The aluminium sphere on a rigid flat of the tangential-law tests and of
benchmarks/tangential_exact.py: its constants, its exact oblique impacts (tests/mdr_reference.py),
the seeded random histories of P and δ_t and the checker of exact theory's invariants, and a driver
of 2-D tangential paths at constant overlap through ContactModel.evaluate.

Taichi is initialised only when a driver is built, so importing this module costs nothing (no
`from __future__ import annotations` here: Taichi reads the kernel's annotations as objects).
"""
import math

import numpy as np

import mdr_reference as ref
from epdem import materials as M

E, NU, R, MU, RHO = 70e9, 0.3, 5e-3, 0.3, 2700.0
ALU = M.Material(youngs_modulus=E, poisson_ratio=NU, friction=MU, density=RHO,
                 yield_stress=1e12, ca_hat=0.0, kc_hat=0.0)  # σ_Y so high that P < P_Y everywhere
E_STAR = M.effective_modulus(ALU, None)
G_STAR = 4.0 * M.effective_shear(ALU, None)  # 1/G_eff = (2 − ν)/G: G* = 4 G_eff (2G*a = 8aG_eff)
MASS = RHO * 4.0 / 3.0 * math.pi * R**3
INERTIA = 0.4 * MASS * R**2
KAPPA = M.mindlin_ratio(NU)
V_N = 0.5
BED = (E_STAR, G_STAR, R, MU)
PSI1 = (0.05, 0.1, 0.3, 0.6, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0)
DELTA_N = 1e-7  # the constant overlap of the 2-D paths


def impact(psi1, steps=1500):
    """The exact elastic oblique impact at v_n = V_N with the tangential impact parameter Ψ1."""
    return ref.oblique_impact(E_STAR, G_STAR, R, MASS, INERTIA, MU, V_N, psi1 * MU * V_N / KAPPA, steps=steps, n=1500)


def slip_scale():
    """(μP/K_T0, P) at DELTA_N (Hertz, eq. 2.2)."""
    p = 4.0 / 3.0 * E_STAR * math.sqrt(R) * DELTA_N**1.5
    return MU * p / (8.0 * M.effective_shear(ALU, None) * math.sqrt(R * DELTA_N)), p


def polyline(corners, per_leg):
    """The points of straight legs between the corners (k × 2), per_leg points a leg, the last corner included."""
    corners = np.asarray(corners, float)
    return np.concatenate([np.linspace(a, b, per_leg, endpoint=False) for a, b in zip(corners[:-1], corners[1:])]
                          + [corners[-1:]])


def vector_bed_path(path):
    """Q of the vector spring bed after each increment of path (N × 2, from the origin) at DELTA_N."""
    _p, q = ref.driven(BED, np.full(path.shape[0], DELTA_N), path, vector=True)
    return q[1:]


def random_walk_history(seed, n=2000):
    """P and δ_t as bounded random walks: δ_n reflects inside [0.3, 1] δ_0 (steps ±3 % δ_0, normal),
    δ_t inside ±1.5 φ0/K0 (steps of 2 % of it, normal), φ0/K0 = μP/K_T0 at δ_0 = 1 µm."""
    rng = np.random.default_rng(seed)
    d0 = 1e-6
    span = MU * 4.0 / 3.0 * E_STAR * math.sqrt(R) * d0**1.5 / (2.0 * G_STAR * math.sqrt(R * d0))
    dn = np.empty(n)
    dt = np.empty(n)
    x, y = 0.6 * d0, 0.0
    for k in range(n):
        x += rng.normal(0.0, 0.03 * d0)
        y += rng.normal(0.0, 0.02 * 1.5 * span)
        x = 2 * 0.3 * d0 - x if x < 0.3 * d0 else (2 * d0 - x if x > d0 else x)
        y = max(min(y, 1.5 * span), -1.5 * span)
        dn[k], dt[k] = x, y
    return dn, dt


def k_stick(dn):
    """K_T0 of an elastic contact at overlap δ_n: 2G*a = 8aG_eff (eq. 2.2), a = √(R δ_n)."""
    return 2.0 * G_STAR * np.sqrt(R * np.asarray(dn))


def held_walk_history(seed, n=2000):
    """random_walk_history with δ_t held over every other block of 50 steps (P keeps walking)."""
    dn, dt = random_walk_history(seed, n)
    for start in range(50, n, 100):
        dt[start:start + 50] = dt[start - 1]
    return dn, dt


def invariant_excess(dn, dt, p, q):
    """(step bound, rising P, falling P) excess over the invariants of exact theory, / μP_max:
    |ΔQ| ≤ K_T0|Δδ| + μ|ΔP| per step (K_T0 at the larger P); at fixed δ_t, rising P leaves Q
    unchanged and falling P moves Q by at most μ|ΔP|; the fourth value is how far a falling P moved
    Q *with* the last slip s (s·ΔQ > 0). Exact theory does that too, where a spring deep in the
    contact sits on the opposite Coulomb limit (left there by an earlier excursion and a rise of P):
    the bed reaches 0.8 % of μP_max on these walks, so s·ΔQ ≤ 0 is not an invariant of exact theory
    for arbitrary histories, and is reported, not asserted."""
    ddt, dp, dq = np.diff(dt), np.diff(p), np.diff(q)
    k0 = k_stick(np.maximum(dn[1:], dn[:-1]))
    phi = MU * p.max()
    bound = float(np.max(np.abs(dq) - k0 * np.abs(ddt) - MU * np.abs(dp))) / phi
    held = ddt == 0.0
    last = np.sign(ddt)
    for k in range(1, last.size):  # s: the sign of the last non-zero increment
        if last[k] == 0.0:
            last[k] = last[k - 1]
    rise, fall = held & (dp > 0.0), held & (dp < 0.0)
    against = -last[fall] * dq[fall]  # > 0: against the last slip
    return (bound, float(np.abs(dq[rise]).max()) / phi,
            float(np.max(np.abs(dq[fall]) - MU * np.abs(dp[fall]))) / phi, float(np.max(-against)) / phi)


def planar_path_driver(material):
    """path(model, δ_n, Δξ) -> Q: the tangential force after each 2-D increment Δξ (N × 2) at a
    constant overlap δ_n, through ContactModel.evaluate, for a sphere of radius R and mass MASS of
    this material on a rigid flat. ``model`` may name the VQZ TFD's history as ``elastic:algorithm-3.1``.
    Each model's kernel is compiled on its first use."""
    from epdem.kernels import runtime
    runtime.init()
    import taichi as ti

    from epdem.kernels.contact_model import ContactModel, ModelConfig
    from epdem.kernels.pair_table import make_contact_params, pair_struct

    built = {}

    def build(label):
        name, _, history = label.partition(":")
        model = ContactModel(ModelConfig.for_model(name, **({"tangential_history": history} if history else {})))
        vec3 = model.vec3
        pair = pair_struct().field(shape=())
        params_of = make_contact_params(model)

        @ti.kernel
        def run(delta: ti.f64, dxi: ti.types.ndarray(), out: ti.types.ndarray()):
            prm = params_of(pair[None], R, MASS)
            n = vec3(0.0, 0.0, 1.0)
            ti.loop_config(serialize=True)
            for _ in range(1):
                st = model.State()
                model.fresh_state(st, prm)
                for k in range(dxi.shape[0]):
                    o = model.evaluate(st, prm, delta, 0.0, n, vec3(dxi[k, 0], dxi[k, 1], 0.0), vec3(0.0))
                    out[k, 0], out[k, 1] = o.ft[0], o.ft[1]

        def go(delta, dxi):
            pair[None] = M.pair_constants(name, material, None)
            dxi = np.ascontiguousarray(dxi, np.float64)
            out = np.zeros((dxi.shape[0], 2))
            run(delta, dxi, out)
            return out

        return go

    def path(label, delta, dxi):
        if label not in built:
            built[label] = build(label)
        return built[label](delta, dxi)

    return path
