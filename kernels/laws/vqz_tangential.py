"""The Vu-Quoc–Zhang TFD: the tangential law of the paper's pair, with K_T0 from the normal law
(eqs. 2.2, 3.5–3.8), applied in 3-D by the line rule (epdem.kernels.laws.line_rule). Its history
is carried one of two ways (the law's variants, the first the default):

* ``slip-profile``: the Mindlin–Deresiewicz spring bed that Algorithm 3.1 approximates, kept
  exactly up to a bounded number of breakpoints (epdem.kernels.slip_profile): right for every
  history, reversals under falling P included (docs/contact-models.md "Tangential history");
* ``algorithm-3.1``: Algorithm 3.1 of Zhang & Vu-Quoc (2007) in our reading (eqs. 2.1–2.25,
  epdem.kernels.tangential_laws.vqz_tangential) with, unless compiled out, the memory of the
  turning point before Q*: the paper's branches as printed, for reproducing the paper.
"""
from .registry import Law, register

HISTORIES = ("slip-profile", "algorithm-3.1")

LAW = register(Law(name="vqz", kind="tangential", module=__name__, variants=HISTORIES,
                   summary="Vu-Quoc–Zhang TFD (Mindlin–Deresiewicz with the NFD's K_T0, eqs. 2.1–2.25, 3.5–3.8), "
                   "history: " + " or ".join(HISTORIES) + ", on the 3-D line rule",
                   line_rule=True))


def build(ctx):
    import taichi as ti

    from .. import slip_profile as sp
    from .. import tangential_laws as tl
    from .line_rule import build_line_rule, line_history

    if ctx.cfg.tangential_history == "slip-profile":
        tol = 10.0 * ctx.rtol  # profile points collinear to 1e-12 (f64), 2e-5 (f32) of the slopes' size
        vec = ti.types.vector(sp.PROFILE_POINTS, ctx.f)
        history = line_history(state=dict(prof_r=vec, prof_w=vec, prof_m=ti.i32), fresh=sp.profile_reset,
                               anchor=sp.profile_anchor, energy=sp.profile_energy)

        @ti.func
        def scalar_law(st: ti.template(), dd, p, k0, k_stick, mu):
            return tl.slip_profile_tangential(st, dd, p, k0, k_stick, mu, tol)
    else:
        memory = ctx.cfg.masing_memory

        @ti.func
        def forget_turning_point(st: ti.template()):
            st.q_mem = 0.0

        @ti.func
        def anchor(st: ti.template(), q, k_stick, phi):
            forget_turning_point(st)  # a virgin excursion has no turning point yet

        history = line_history(state=dict(q_mem=ctx.f), fresh=forget_turning_point, anchor=anchor) if memory \
            else line_history()

        @ti.func
        def scalar_law(st: ti.template(), dd, p, k0, k_stick, mu):
            return tl.vqz_tangential(st, dd, p, k0, mu, memory)

    return build_line_rule(ctx, scalar_law, ctx.normal.mindlin_stiffness, history, store_k0=True)
