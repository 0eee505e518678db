"""The 3-D rule shared by the tangential laws with a scalar history (VQZ TFD, Walton–Braun): the
scalar law acts along the line t̂ of the current excursion (docs/contact-models.md "The 3-D rule")."""
from types import SimpleNamespace


def line_history(state=None, fresh=None, anchor=None, energy=None):
    """What a scalar law keeps beyond Q, Q*, the excursion sign and the last direction: its state
    fields, fresh(st) (zero history), anchor(st, q, K_stick, μP) (the history of a virgin excursion at
    force q ≥ 0 along a new line) and energy(st, K_T0) (the elastic energy of the line part; None:
    Q²/(2K_T0))."""
    return SimpleNamespace(state=state or {}, fresh=fresh, anchor=anchor, energy=energy)


def build_line_rule(ctx, scalar_law, initial_stiffness, history, store_k0):
    """The parts of a line-rule tangential law: scalar_law(st, dd, p, k0, k_stick, mu) -> branch
    advances q along t̂; initial_stiffness(st, prm, p, a_e, branch_n) gives (K_T0, K_stick(a)), the
    full-stick stiffness and that of an elastic contact of the same radius; history (:func:`line_history`)
    the law's own memory; store_k0 keeps K_T0 in the state (its stored energy uses it)."""
    import taichi as ti

    from .. import tangential_laws as tl

    vec3 = ctx.vec3
    f = ctx.f
    rotate_into_plane = ctx.rotate_into_plane
    # Q = q t̂ + q_perp (n × t̂): the perpendicular part is a scalar along n × t̂ (the 3-D rule)
    state = dict(q=f, q_star=f, exc=f, last_dir=f, t_dir=vec3, q_perp=f)
    if store_k0:
        state.update(k0=f)
    state.update(history.state)
    keeps_history, exact_energy = history.fresh is not None, history.energy is not None

    @ti.func
    def fresh(st: ti.template(), prm):
        tl.reset_tangential(st)
        st.t_dir = vec3(0.0)
        st.q_perp = 0.0
        if ti.static(store_k0):
            st.k0 = 0.0
        if ti.static(keeps_history):
            history.fresh(st)

    line_rule = make_line_rule(scalar_law, history)

    @ti.func
    def force(st: ti.template(), prm, p, p_total, a_e, branch_n, n, dxi, vt, aux):
        # t̂ turns with the tangent plane, and n × t̂ with it: Q_⊥ ⟂ t̂ is kept exactly
        st.t_dir = rotate_into_plane(st.t_dir, n)
        k0, k_stick = initial_stiffness(st, prm, p, a_e, branch_n)
        ft, branch_t = line_rule(st, prm, dxi, p, k0, k_stick, n)
        if ti.static(store_k0):
            st.k0 = k0
        return ft, branch_t

    @ti.func
    def energy(st, prm, delta):
        """|Q|²/(2 K), K = K_T0 (store_k0) or k_t: the energy of an unloading at the initial
        unloading stiffness, a lower bound, as the unloading tangent falls below it while Q falls
        (so the dissipation reported is an upper bound)."""
        k = prm.k_t
        if ti.static(store_k0):
            k = st.k0
        e_t = 0.0
        if ti.static(exact_energy):  # the line part exact, the perpendicular one linear
            e_t = history.energy(st, k)
            if k > 0.0:
                e_t += 0.5 * st.q_perp * st.q_perp / k
        else:
            q2 = st.q * st.q + st.q_perp * st.q_perp
            if k > 0.0:
                e_t = 0.5 * q2 / k
        return e_t

    return ctx.part(state=state, fresh=fresh, force=force, energy=energy, line_rule=True)


def make_line_rule(scalar_law, history):
    """line_rule(st, prm, Δξ, P, K_T0, K_stick, n) -> (Q, branch): the 3-D rule around scalar_law."""
    import taichi as ti

    from .. import tangential_laws as tl

    anchors = history.anchor is not None

    @ti.func
    def anchor_line(st: ti.template(), direction, q, k_stick, phi):
        """Start a virgin excursion of the scalar law along ``direction`` at force 0 ≤ q ≤ φ = μP."""
        st.t_dir = direction
        st.q = q
        st.q_star = 0.0
        st.exc = 1.0
        st.last_dir = 1.0
        if ti.static(anchors):
            history.anchor(st, q, k_stick, phi)

    @ti.func
    def line_rule(st: ti.template(), prm, dxi, p, k0, k_stick, n):
        """The 3-D rule: the scalar law acts along the line t̂ of the current excursion; the part
        of the increment along n × t̂ loads a perpendicular force q_perp (n × t̂) with the
        full-stick stiffness K_T0. Where that would take |Q| past μP the step is a Coulomb return
        map on the vector: the elastic predictor Q_n + K_T0 Δξ scaled to μP, and the line
        re-anchored on it as a sliding excursion, so that at gross slip the friction turns with
        the slip. When the perpendicular part outgrows the line part below the limit, the line is
        re-anchored on the force direction as a virgin excursion.
        Returns Q = q t̂ + q_perp (n × t̂) and the branch code."""
        mu = prm.mu
        phi = mu * p
        if st.exc == 0.0 and st.q == 0.0 and dxi.norm_sqr() > 0.0:
            st.t_dir = dxi.normalized()
        side = n.cross(st.t_dir)  # the in-plane unit vector ⟂ t̂ (0 before the first increment)
        q_old = st.q * st.t_dir + st.q_perp * side
        dd = dxi.dot(st.t_dir)
        d_perp = dxi.dot(side)  # Δξ = Δδ t̂ + Δξ_⊥ (n × t̂): Δξ lies in the tangent plane
        branch = scalar_law(st, dd, p, k0, k_stick, mu)
        q_perp = 0.0
        if branch != tl.T_RESET:
            q_perp = st.q_perp + k0 * d_perp
        mag2 = st.q * st.q + q_perp * q_perp  # |Q|²: the square root only where |Q| itself is needed
        if mag2 > phi * phi and mag2 > 0.0:
            trial = q_old + k0 * dxi
            if trial.norm_sqr() <= phi * phi:  # the scalar law slid where the predictor did not
                trial = st.q * st.t_dir + q_perp * side
            anchor_line(st, trial.normalized(), phi, k_stick, phi)
            q_perp = 0.0
            if branch < tl.T_SLIDING:
                branch += tl.T_SLIDING
        elif q_perp * q_perp > ti.max(st.q * st.q, st.q_star * st.q_star):
            mag = ti.sqrt(mag2)
            anchor_line(st, (st.q * st.t_dir + q_perp * side) * (1.0 / mag), mag, k_stick, phi)
            q_perp = 0.0
        st.q_perp = q_perp
        return st.q * st.t_dir + q_perp * side, branch

    return line_rule
