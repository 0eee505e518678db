"""Material-pair constants and their per-contact evaluation.

What depends only on the two materials (E*, G_eff, μ, the dimensionless plastic
coefficients, stiffnesses, damping) is computed once on the host
(:mod:`app.materials`) and stored per pair; what depends on the contact's own R*
(P_Y ∝ R*², C_a ∝ 1/R*, K_c ∝ 1/R*², model-notes §3) is evaluated per contact here,
so polydisperse and wall contacts each get their own values.
"""
import taichi as ti

from .runtime import real

PAIR_FIELDS = ("e_star", "g_eff", "mu", "py_hat", "ay_r", "ca_r", "kc_r2", "k_n", "k_t", "k_unload", "zeta", "beta", "beta_t", "mu_r")


def pair_struct():
    f = real()
    return ti.types.struct(**{name: f for name in PAIR_FIELDS})


@ti.func
def reduced(a, b):
    """a b / (a + b): the reduced radius R* or mass m* of a pair."""
    return a * b / (a + b)


def make_contact_params(model):
    """Return a ti.func (pair constants, R*, m*) -> model.Params."""
    Params = model.Params

    @ti.func
    def contact_params(pc, r_star, m_star):
        inv_r = 1.0 / r_star
        return Params(
            e_star=pc.e_star, g_eff=pc.g_eff, r_star=r_star, m_star=m_star, mu=pc.mu,
            p_y=pc.py_hat * r_star * r_star, a_y=pc.ay_r * r_star, c_a=pc.ca_r * inv_r, k_c=pc.kc_r2 * inv_r * inv_r,
            k_n=pc.k_n, k_t=pc.k_t, k_unload=pc.k_unload, zeta=pc.zeta, beta=pc.beta, beta_t=pc.beta_t, mu_r=pc.mu_r,
        )

    return contact_params
