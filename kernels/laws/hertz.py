"""Hertz's elastic normal law, P = (4/3) E* √R* δ^{3/2} (eq. 3.1 with a = √(R* δ)), and the host-side
Hertz relations the calibration and presets use."""
import numpy as np

from .registry import Law, register

LAW = register(Law(name="hertz", kind="normal", module=__name__,
                   summary="Hertz elastic, P = (4/3) E* √R* δ^{3/2} (eq. 3.1)"))


def hertz_contact_radius(p, e_star, r_star):
    """Elastic contact radius ``a^e = (3 P R* / (4 E*))^(1/3)`` (eq. 3.1)."""
    return np.cbrt(3.0 * np.asarray(p, dtype=float) * r_star / (4.0 * e_star))


def hertz_overlap(p, e_star, r_star):
    """Hertz overlap ``delta_n = (a^e)^2 / R*`` (eq. 1.10 with no plasticity)."""
    return hertz_contact_radius(p, e_star, r_star) ** 2 / r_star


def build(ctx):
    """The law's @ti.func parts: no state beyond P; a^e = √(R* δ)."""
    import taichi as ti

    from .. import normal_laws as nl

    @ti.func
    def fresh(st: ti.template(), prm):
        pass

    @ti.func
    def force(st: ti.template(), prm, delta):
        a_e = ti.sqrt(prm.r_star * delta)
        return nl.hertz_force(prm.e_star, a_e, delta), nl.N_ELASTIC_VIRGIN, a_e

    @ti.func
    def damping_stiffness(prm, a_e):
        """The tangent normal stiffness dP/dδ = 2 E* a at the contact radius a."""
        return 2.0 * prm.e_star * a_e

    @ti.func
    def rolling_stiffness(prm, delta):
        """k_n of the rolling spring: the tangent Hertz stiffness 2 E* √(R* δ)."""
        return 2.0 * prm.e_star * ti.sqrt(prm.r_star * ti.max(delta, 0.0))

    @ti.func
    def mindlin_stiffness(st: ti.template(), prm, p, a_e, branch_n):
        """(K_T0, K_stick(a)): both 8 G_eff a (eq. 2.2)."""
        k0 = 8.0 * a_e * prm.g_eff
        return k0, k0

    @ti.func
    def energy(st, prm, delta):
        """∫ of the unloading curve: P δ / (5/2)."""
        return 0.4 * st.p * ti.max(delta - 0.0, 0.0)

    return ctx.part(state={}, fresh=fresh, force=force, damping_stiffness=damping_stiffness,
                    rolling_stiffness=rolling_stiffness, mindlin_stiffness=mindlin_stiffness, energy=energy)
