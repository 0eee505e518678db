"""The Vu-Quoc–Zhang elasto-plastic NFD (normal force–displacement), with its two unloading laws.

Virgin loading: eqs. (1.6)–(1.12) (epdem.kernels.normal_laws.vqz_virgin_force); unloading, one of
``thornton-radius`` (a Hertz-type curve with Thornton's radius) or ``vqz`` (eq. 1.10 with a^p and
C_R frozen at P_max), chosen at compile time (docs/contact-models.md "NFD unloading"). It also
gives the TFD its (K_T0)_{P} (eqs. 2.2, 3.5, 3.7, 3.8). P_Y ∝ R*², a_Y ∝ R*, C_a ∝ 1/R*,
K_c ∝ 1/R*² are evaluated per contact from per-pair constants per unit R*.
"""
import math

from . import hertz
from .registry import Law, MissingValue, register

YIELD_PRESSURE_FACTOR = 1.61  # p0 = 1.61 σ_Y at incipient yield (docs/contact-models.md)
UNLOADING_LAWS = ("thornton-radius", "vqz")  # the first is the default


def yield_force(e_star: float, r_star: float, sigma_y: float) -> float:
    """Hertz force at incipient yield, P_Y = π³ R*² p0³ / (6 E*²): the Hertz maximum pressure
    p0 = 2 E* a / (π R*) reaches 1.61 σ_Y (36.45 N for the paper's aluminium spheres)."""
    p0 = YIELD_PRESSURE_FACTOR * sigma_y
    return math.pi**3 * r_star**2 * p0**3 / (6.0 * e_star**2)


def yield_contact_radius(e_star: float, r_star: float, sigma_y: float) -> float:
    """The Hertz contact radius at incipient yield, a_Y = π p0 R* / (2 E*) (eq. 3.1 at P_Y)."""
    return math.pi * YIELD_PRESSURE_FACTOR * sigma_y * r_star / (2.0 * e_star)


def pair_yield_stress(a, b) -> float | None:
    """The pair yields when the weaker body yields: min σ_Y (a rigid wall never yields)."""
    ys = [m.yield_stress for m in (a, b) if m is not None and m.yield_stress is not None]
    return min(ys) if ys else None


def pair_constants(pair) -> dict:
    """P_Y and a_Y per unit R*² and R*, C_a and K_c per 1/R* and 1/R*² (scaled per contact)."""
    sy = pair_yield_stress(pair.a, pair.b)
    if sy is None:
        raise MissingValue(f"yield_stress is required by the {pair.model} model (add yield_stress in Pa)")
    if pair.a.ca_hat is None or pair.a.kc_hat is None:
        raise MissingValue("plastic coefficients missing (give C_a and K_c, or let the scene calibrate them)")
    return dict(py_hat=yield_force(pair.e_star, 1.0, sy), ay_r=yield_contact_radius(pair.e_star, 1.0, sy),
                ca_r=pair.a.ca_hat / sy, kc_r2=pair.a.kc_hat / sy)


LAW = register(Law(
    name="vqz", kind="normal", module=__name__,
    summary="Vu-Quoc–Zhang elasto-plastic NFD (eqs. 1.6–1.12), unloading: " + " or ".join(UNLOADING_LAWS),
    pair_fields=("py_hat", "ay_r", "ca_r", "kc_r2"),
    params={"p_y": ("py_hat", 2), "a_y": ("ay_r", 1), "c_a": ("ca_r", -1), "k_c": ("kc_r2", -2)},
    required_keys=(("yield_stress", "add yield_stress: <Pa>"),),
    pair_constants=pair_constants, variants=UNLOADING_LAWS,
))


def build(ctx):
    """The law's state fields and @ti.func parts for one compiled model."""
    import taichi as ti

    from .. import normal_laws as nl

    f = ctx.f
    unloading = ctx.cfg.normal_unloading
    rtol = ctx.rtol
    state = dict(p_max=f, delta_p=f)
    if unloading == "thornton-radius":
        state.update(k_u=f)
    state.update(a_e=f)
    if unloading == "vqz":
        state.update(a_p_max=f, s_u=f)  # a^p(P_max), √(C_R(P_max) R*)
    else:
        state.update(c_u=f, a_u_ratio=f)

    @ti.func
    def fresh(st: ti.template(), prm):
        st.p_max = 0.0
        st.delta_p = 0.0
        st.a_e = 0.0
        # both unloading curves start as Hertz: a^e = √(R* δ), P = (4/3) E* √R* δ^{3/2}
        if ti.static(unloading == "vqz"):
            st.a_p_max = 0.0
            st.s_u = ti.sqrt(prm.r_star)
        else:
            st.k_u = nl.hertz_coefficient(prm.e_star, prm.r_star)
            st.c_u = ti.sqrt(prm.r_star)
            st.a_u_ratio = 1.0

    @ti.func
    def force(st: ti.template(), prm, delta):
        """(P, branch, a^e(P))."""
        return nl.elastoplastic_normal(st, delta, prm.e_star, prm.r_star, prm.p_y, prm.a_y,
                                       prm.c_a, prm.k_c, rtol, unloading)

    @ti.func
    def mindlin_stiffness(st: ti.template(), prm, p, a_e, branch_n):
        """(K_T0)_{P_{n+1}}: eq. (2.2) elastic; eq. (3.7) with (3.5) on virgin plastic loading,
        with (3.8) otherwise once P_max > P_Y (our reading, docs). a_e = a^e(P). Off the virgin
        curve (3.7)–(3.8) give C_R(P_max) · 8 G_eff a, a the contact radius of the unloading law in
        use (nl.unloading_contact_radius): a^e + a^p_max for ``vqz`` (the paper's a^ep), a_u for
        ``thornton-radius``; K_T0 / K_stick(a) = C_R(P_max). Returns (K_T0, K_stick(a)):
        K_stick(a) = 8 a G_eff, the full-stick stiffness of an elastic contact of the same radius
        (K_T0 = K_stick(a) (E*)^ep/E*: eq. 3.7)."""
        k_stick = 0.0
        modulus_ratio = 1.0  # (E*)^ep / E*
        if branch_n == nl.N_PLASTIC_VIRGIN:
            a_ep = a_e + nl.plastic_contact_radius(p, prm.p_y, prm.c_a)
            e_ep = 3.0 * p * nl.curvature_factor(p, prm.p_y, prm.k_c) * prm.r_star / (4.0 * a_ep * a_ep * a_ep)
            k_stick = 8.0 * a_ep * prm.g_eff
            modulus_ratio = e_ep / prm.e_star
        elif st.p_max > prm.p_y:
            k_stick = 8.0 * nl.unloading_contact_radius(st, a_e, unloading) * prm.g_eff
            modulus_ratio = nl.curvature_factor(st.p_max, prm.p_y, prm.k_c)
        else:
            k_stick = 8.0 * a_e * prm.g_eff
        return k_stick * modulus_ratio, k_stick

    @ti.func
    def energy(st, prm, delta):
        """∫ of the current unloading curve: the ``vqz`` curve's (nl.vqz_unloading_energy), or
        P (δ − δ_p)/(5/2) for the Hertz-type curve."""
        e_n = 0.0
        if ti.static(unloading == "vqz"):
            e_n = nl.vqz_unloading_energy(st)
        else:
            e_n = 0.4 * st.p * ti.max(delta - st.delta_p, 0.0)
        return e_n

    hertz_type = hertz.build(ctx)  # the tangent stiffnesses 2 E* a that damping and rolling use
    return ctx.part(hertz_type, state=state, fresh=fresh, force=force, mindlin_stiffness=mindlin_stiffness,
                    energy=energy)
