"""The aluminium sphere on a rigid flat of the tangential-law tests and of
benchmarks/tangential_exact.py: its constants, its exact oblique impacts (tests/mdr_reference.py)
and a driver of 2-D tangential paths at constant overlap through ContactModel.evaluate.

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


def planar_path_driver(material):
    """path(model, δ_n, Δξ) -> Q: the tangential force after each 2-D increment Δξ (N × 2) at a
    constant overlap δ_n, through ContactModel.evaluate, for a sphere of radius R and mass MASS of
    this material on a rigid flat. Each model's kernel is compiled on its first use."""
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

    def path(name, delta, dxi):
        if name not in built:
            built[name] = build(name)
        return built[name](delta, dxi)

    return path
