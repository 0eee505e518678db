"""Walton & Braun (1986): the bilinear NFD (eqs. 1.1–1.2; K1 = k_n on loading, K2 = k_n/e² on
unloading) and their TFD (eqs. 1.3–1.4, Q* recorded at every reversal, K_T0 = k_t) on the 3-D line rule."""
from . import linear
from .registry import Law, register


def normal_constants(pair) -> dict:
    k_n = linear.normal_stiffness(pair)
    e = linear.restitution(pair)
    return dict(k_n=k_n, k_unload=k_n / (e * e))  # e = √(K1/K2), eq. (1.2)


def contact_time(mat, mass, hertz_time):
    """Half-period at the unloading stiffness K2 = k_n/e² (the faster branch)."""
    return linear.oscillator_time(mass, mat.normal_stiffness / mat.restitution**2)


NORMAL = register(Law(
    name="walton-braun", kind="normal", module=__name__,
    summary="Walton–Braun bilinear, K1 = k_n loading, K2 = k_n/e² unloading (eqs. 1.1–1.2)",
    pair_fields=("k_n", "k_unload"), params={"k_n": ("k_n", 0), "k_unload": ("k_unload", 0)},
    required_keys=(linear.RESTITUTION_KEY, linear.STIFFNESS_KEY),
    pair_constants=normal_constants, contact_time=contact_time, builder="build_normal",
))
TANGENTIAL = register(Law(
    name="walton-braun", kind="tangential", module=__name__,
    summary="Walton–Braun TFD (eqs. 1.3–1.4), K_T0 = k_t, on the 3-D line rule",
    pair_fields=("k_t",), params={"k_t": ("k_t", 0)}, required_keys=(linear.STIFFNESS_KEY,),
    pair_constants=linear.spring_constants, builder="build_tangential", line_rule=True,
))


def build_normal(ctx):
    import taichi as ti

    from .. import normal_laws as nl

    f = ctx.f

    @ti.func
    def fresh(st: ti.template(), prm):
        st.p_max = 0.0
        st.delta_p = 0.0
        st.k_u = prm.k_unload

    @ti.func
    def force(st: ti.template(), prm, delta):
        p, branch = nl.walton_braun_normal(st, delta, prm.k_n, prm.k_unload)
        return p, branch, 0.0

    @ti.func
    def stiffness(prm, at):
        return prm.k_n

    @ti.func
    def energy(st, prm, delta):
        """P (δ − δ_p)/2, the area under the unloading line."""
        return 0.5 * st.p * ti.max(delta - st.delta_p, 0.0)

    return ctx.part(state=dict(p_max=f, delta_p=f, k_u=f), fresh=fresh, force=force, damping_stiffness=stiffness,
                    rolling_stiffness=stiffness, energy=energy)


def build_tangential(ctx):
    import taichi as ti

    from .. import tangential_laws as tl
    from .line_rule import build_line_rule, line_history

    @ti.func
    def initial_stiffness(st: ti.template(), prm, p, a_e, branch_n):
        return prm.k_t, prm.k_t

    @ti.func
    def scalar_law(st: ti.template(), dd, p, k0, k_stick, mu):
        return tl.walton_braun_tangential(st, dd, p, k0, mu)

    return build_line_rule(ctx, scalar_law, initial_stiffness, line_history(), store_k0=False)
