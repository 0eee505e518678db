"""Host-side material algebra: effective moduli, yield force, pair constants, presets.

Formulas: E* (eq. 3.3), R* (eq. 3.2), the Mindlin stiffness constant of eq. (2.2)
written as K_T0 = 8 a G_eff with 1/G_eff = (2 − ν_i)/G_i + (2 − ν_j)/G_j. A rigid wall is a
body with 1/E = 0 (it contributes nothing to E* or G_eff). The constants of each contact law
(P_Y, stiffnesses, damping) are its own (epdem.kernels.laws); this module gathers them per pair.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

from epdem.kernels.laws import registry
from epdem.kernels.laws.hertz import hertz_overlap
from epdem.kernels.laws.linear import mindlin_ratio  # noqa: F401 (M.*)
from epdem.kernels.laws.vqz_normal import YIELD_PRESSURE_FACTOR, pair_yield_stress, yield_force  # noqa: F401 (M.*)
from epdem.kernels.model_names import (DEFAULT_NORMAL_UNLOADING, DEFAULT_TANGENTIAL_HISTORY,  # noqa: F401 (M.*)
                                       NORMAL_UNLOADING_LAWS, TANGENTIAL_HISTORIES)

from .errors import UserError


@dataclass(frozen=True)
class Material:
    youngs_modulus: float
    poisson_ratio: float
    friction: float = 0.5
    density: float | None = None
    restitution: float | None = None
    yield_stress: float | None = None
    ca_hat: float | None = None          # C_a σ_Y R* (dimensionless)
    kc_hat: float | None = None          # K_c σ_Y R*² (dimensionless)
    normal_stiffness: float | None = None
    tangential_stiffness: float | None = None

    @property
    def shear_modulus(self) -> float:
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))


def effective_modulus(a: Material, b: Material | None) -> float:
    """E* = ((1 − ν_i²)/E_i + (1 − ν_j²)/E_j)^{-1} (eq. 3.3); b = None is a rigid wall."""
    s = (1.0 - a.poisson_ratio**2) / a.youngs_modulus
    if b is not None:
        s += (1.0 - b.poisson_ratio**2) / b.youngs_modulus
    return 1.0 / s


def effective_shear(a: Material, b: Material | None) -> float:
    """G_eff with K_T0 = 8 a G_eff (eq. 2.2)."""
    s = (2.0 - a.poisson_ratio) / a.shear_modulus
    if b is not None:
        s += (2.0 - b.poisson_ratio) / b.shear_modulus
    return 1.0 / s


def effective_radius(r_i: float, r_j: float | None) -> float:
    """R* = (1/R_i + 1/R_j)^{-1} (eq. 3.2); r_j = None is a plane."""
    return r_i if r_j is None else r_i * r_j / (r_i + r_j)


def pair_constants(model: str, a: Material, b: Material | None, *, friction: float | None = None,
                   restitution: float | None = None, normal_damping: float = 0.0,
                   rolling_friction: float = 0.0, where: str = "material") -> dict:
    """Constants of one material pair for epdem.kernels.pair_table (SI units): E*, G_eff, μ, the
    scene's ζ and μ_r, then each law of the model adds its own (its ``pair_constants``).

    ``friction``/``restitution`` override the particle material's (a `pairs` entry).
    Raises UserError (naming ``where``) when the model needs a value that is missing.
    """
    mu = a.friction if friction is None else friction
    e = a.restitution if restitution is None else restitution
    e_star = effective_modulus(a, b)
    out = dict.fromkeys(registry.pair_fields(), 0.0)
    out.update(e_star=e_star, g_eff=effective_shear(a, b), mu=mu, zeta=normal_damping, mu_r=rolling_friction)
    pair = registry.PairInputs(a=a, b=b, friction=mu, restitution=e, normal_damping=normal_damping,
                               rolling_friction=rolling_friction, e_star=e_star, g_eff=out["g_eff"],
                               model=model, where=where)
    for law in registry.preset(model).laws():
        if law.pair_constants is not None:
            try:
                out.update(law.pair_constants(pair))
            except registry.MissingValue as exc:
                raise UserError(f"{where}: {exc}") from None
    return out


# ---------------------------------------------------------------- presets
def hertz_secant_stiffness(e_star: float, r_star: float, force: float) -> float:
    """force / δ: the linear stiffness that reaches Hertz's overlap at this force."""
    return force / float(hertz_overlap(force, e_star, r_star))


def _aluminium_paper() -> tuple[Material, float, float]:
    """The paper's aluminium spheres (Section 4): R = 0.1 m, E = 70 GPa, ν = 0.3,
    σ_Y = 100 MPa, μ = 0.2, K_c = 2.69e-4 1/N (eq. 1.12). C_a = 2.3e-7 m/N is the
    Kogut–Etsion calibration with the paper's K_c (docs/restitution-references.md §3). Restitution 0.7
    (for the damped baselines) is a representative value, not from the paper; the
    linear stiffness is the Hertz secant stiffness at 1500 N (history A's P_max)."""
    r = 0.1
    base = Material(youngs_modulus=70e9, poisson_ratio=0.3, friction=0.2, density=2700.0,
                    restitution=0.7, yield_stress=100e6)
    r_star = effective_radius(r, r)
    e_star = effective_modulus(base, base)
    k_n = hertz_secant_stiffness(e_star, r_star, 1500.0)
    mat = replace(base, ca_hat=2.3e-7 * base.yield_stress * r_star,
                  kc_hat=2.69e-4 * base.yield_stress * r_star**2, normal_stiffness=k_n)
    return mat, r, r


PRESETS = {"aluminium-paper": _aluminium_paper}
