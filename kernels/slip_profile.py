"""The Mindlin–Deresiewicz memory of a tangential contact as a slip profile (Taichi functions).

Exact Hertz + Cattaneo–Mindlin–Deresiewicz theory for any 1-D tangential history with varying
P is the method of dimensionality reduction (Popov & Heß 2015): a bed of independent springs
across the contact, each a stop operator whose Coulomb limit moves with the normal load. Written
over the coordinate r = 2G*x, so that the contact edge is at r = K = 2G*a = 8aG_eff (eq. 2.2's
full-stick stiffness of an elastic contact of radius a), the spring bed of a contact is the
function w(r), 0 ≤ r ≤ K, the tangential force per unit r of the springs at r, and

    Q = ∫₀^K w dr,       |w| ≤ W(r) = Λ (1 − r²/K²),   Λ = 3μP / (2K),

(∫ W dr = μP: full sliding; w constant: Q = K w, full stick). A spring's stiffness per unit r is
c = K_T0/K, 1 for an elastic contact and (E*)^ep/E* for the elasto-plastic one (eq. 3.7), so its
stored energy is ½ ∫ w²/c dr. One step (Δδ, P_{n+1}, K and K_T0 at P_{n+1}) is: springs that come
into contact at the edge take w = 0, springs past it are dropped; every spring takes c·Δδ; each
is returned onto its limit, w ← clamp(w, −W, W). In σ = r² both the limit and the springs that
enter during a step are linear, so w stays piecewise linear in σ, and this module keeps it
exactly as the list of its breakpoints (σ_i, w_i), σ_0 = 0 < … < σ_{m−1} = K², w_{m−1} = 0: the
steps above are exact on that list (the clamp inserts the points where w meets ±W and drops
those on the limit between them).

Only the memory is bounded: where a step leaves more than PROFILE_POINTS breakpoints, two
neighbouring ones are merged into one placed so that Q is unchanged (:func:`merge_pair`),
choosing the pair whose merge changes w least. Histories that load and unload along the
Mindlin curves need three to five points (exactly); an impact history, whose springs enter the
contact at a ratio Δδ/ΔP that keeps changing, needs more, and 8 points follow the exact bed
within 1.1 % of max|Q| there (docs/validation.md).

For an elasto-plastic contact the bed spans the NFD's contact radius with the Hertzian limit
shape and the springs' stiffness (E*)^ep/E*: it has the NFD's full-stick stiffness K_T0 and
slides at μP; a jump of (E*)^ep ((3.5) → (3.8)) changes the stiffness of the next increments, not
the force. Below P_Y it is the exact bed of the elastic contact.
"""
import taichi as ti

PROFILE_POINTS = 8  # the breakpoints a contact keeps (16 reals of state)
WORK_POINTS = 3 * PROFILE_POINTS + 2  # a step's working list: its domain point and ≤ 2 crossings per segment


@ti.func
def segment_force(r1, u1, r2, u2):
    """∫ w dr over one segment, w linear in σ = r² from u1 at r1 to u2 at r2 (exact):
    (r2 − r1) [u1 (2r2 + r1) + u2 (r2 + 2r1)] / (3 (r1 + r2))."""
    q = 0.0
    if r2 > r1:
        q = (r2 - r1) * (u1 * (2.0 * r2 + r1) + u2 * (r2 + 2.0 * r1)) / (3.0 * (r1 + r2))
    return q


@ti.func
def segment_energy(r1, u1, r2, u2):
    """½ ∫ w² dr over one segment, w linear in σ from u1 at r1 to u2 at r2 (w² is of degree 4 in
    r: three-point Gauss–Legendre in r is exact)."""
    e = 0.0
    if r2 > r1:
        s1, s2 = r1 * r1, r2 * r2
        mid, half = 0.5 * (r1 + r2), 0.5 * (r2 - r1)
        slope = (u2 - u1) / (s2 - s1)
        off = 0.7745966692414834 * half  # √(3/5) of the half-width
        e = 0.0
        for k in ti.static(range(3)):
            r = mid + (k - 1) * off
            w = 8.0 / 9.0 if k == 1 else 5.0 / 9.0
            u = u1 + slope * (r * r - s1)
            e += w * u * u
        e *= 0.5 * half
    return e


@ti.func
def profile_reset(st: ti.template()):
    """No springs in contact: the single point (0, 0). The slots past the profile's length are
    kept at zero everywhere, so that a contact's state does not depend on the row's earlier use."""
    st.prof_m = 1
    st.prof_s = ti.Vector.zero(float, PROFILE_POINTS)
    st.prof_u = ti.Vector.zero(float, PROFILE_POINTS)


@ti.func
def profile_anchor(st: ti.template(), q, k_edge, phi):
    """The virgin Cattaneo–Mindlin profile at force 0 ≤ q ≤ φ = μP on a contact of edge K = k_edge:
    w = min(c, W) with c = Λ [1 − (1 − q/φ)^{2/3}] (Q = φ [1 − (1 − c/Λ)^{3/2}])."""
    big_l = 1.5 * phi / k_edge
    frac = ti.max(1.0 - q / phi, 0.0)
    c = big_l * (1.0 - frac ** (2.0 / 3.0))
    big_s = k_edge * k_edge
    profile_reset(st)
    st.prof_u[0] = c
    if c < big_l:
        st.prof_s[1] = big_s * (1.0 - c / big_l)
        st.prof_u[1] = c
        st.prof_s[2] = big_s
        st.prof_u[2] = 0.0
        st.prof_m = 3
    else:
        st.prof_s[1] = big_s
        st.prof_u[1] = 0.0
        st.prof_m = 2


@ti.func
def profile_force(st: ti.template()):
    """Q = ∫ w dr of the stored profile."""
    q = 0.0
    r_prev = 0.0
    for i in range(1, st.prof_m):
        r = ti.sqrt(st.prof_s[i])
        q += segment_force(r_prev, st.prof_u[i - 1], r, st.prof_u[i])
        r_prev = r
    return q


@ti.func
def profile_energy(st, k0):
    """½ ∫ w²/c dr, c = K_T0/K: the elastic energy of the springs (exact for the profile), with
    K_T0 = k0 of the last step and K its edge."""
    e = 0.0
    r_prev = 0.0
    for i in range(1, st.prof_m):
        r = ti.sqrt(st.prof_s[i])
        e += segment_energy(r_prev, st.prof_u[i - 1], r, st.prof_u[i])
        r_prev = r
    if k0 > 0.0:
        e *= r_prev / k0
    return e


@ti.func
def emit(ws: ti.template(), wu: ti.template(), m, s, u, tol):
    """Append (s, u) to the working list; a point that continues the last segment's line (or
    repeats its position) replaces the last point instead. Returns the new length."""
    extend = True
    if m >= 1 and s <= ws[m - 1]:
        extend = False  # the same position: the value is the same (u is continuous)
    elif m >= 2:
        ds0, du0 = ws[m - 1] - ws[m - 2], wu[m - 1] - wu[m - 2]
        ds1, du1 = s - ws[m - 2], u - wu[m - 2]
        if ti.abs(du0 * ds1 - du1 * ds0) <= tol * (ti.abs(du0 * ds1) + ti.abs(du1 * ds0)):
            m -= 1  # collinear: the new point replaces the last
    if extend and m < WORK_POINTS:
        ws[m] = s
        wu[m] = u
        m += 1
    return m


@ti.func
def clamped_crossings(ws: ti.template(), wu: ti.template(), m, s0, u0, s1, u1, big_l, big_s, tol):
    """Emit the points inside the segment (s0, u0)–(s1, u1) where w meets the limit +W or −W
    (W linear in σ), in order along the segment."""
    t_up, t_dn = 2.0, 2.0  # the crossing parameters (2: none)
    e0, e1 = u0 - big_l * (1.0 - s0 / big_s), u1 - big_l * (1.0 - s1 / big_s)
    if (e0 > 0.0 and e1 < 0.0) or (e0 < 0.0 and e1 > 0.0):
        t_up = e0 / (e0 - e1)
    f0, f1 = u0 + big_l * (1.0 - s0 / big_s), u1 + big_l * (1.0 - s1 / big_s)
    if (f0 > 0.0 and f1 < 0.0) or (f0 < 0.0 and f1 > 0.0):
        t_dn = f0 / (f0 - f1)
    for k in ti.static(range(2)):
        t = ti.min(t_up, t_dn)
        if t > 0.0 and t < 1.0:
            s = s0 + t * (s1 - s0)
            side = 1.0 if t == t_up else -1.0
            m = emit(ws, wu, m, s, side * big_l * (1.0 - s / big_s), tol)
        if t == t_up:
            t_up = 2.0
        else:
            t_dn = 2.0
    return m


@ti.func
def list_force(ws: ti.template(), wu: ti.template(), wr: ti.template(), a, b):
    """∫ w dr of the working list from point a to point b."""
    q = 0.0
    for i in range(a, b):
        q += segment_force(wr[i], wu[i], wr[i + 1], wu[i + 1])
    return q


@ti.func
def merge_pair(ws: ti.template(), wu: ti.template(), wr: ti.template(), m, big_l, big_s):
    """Merge the interior points b, b+1 into one at σ_b or σ_{b+1} with the value that keeps
    ∫ w dr over (a, d) = (b − 1, b + 2), and so Q, unchanged (w at the merged point is linear in
    that integral); among the pairs and the two positions, the merge that moves w least at the
    removed points, within the limit. Returns the new length."""
    best_cost, best_b, best_k, best_u = -1.0, 0, 0, 0.0
    for b in range(1, m - 2):
        a, d = b - 1, b + 2
        target = list_force(ws, wu, wr, a, d)
        for k in ti.static(range(2)):
            x = ws[b + k]
            rx = wr[b + k]
            base = segment_force(wr[a], wu[a], rx, 0.0) + segment_force(rx, 0.0, wr[d], wu[d])
            unit = segment_force(wr[a], 0.0, rx, 1.0) + segment_force(rx, 1.0, wr[d], 0.0)
            if unit > 0.0:
                ux = (target - base) / unit
                if ti.abs(ux) <= big_l * (1.0 - x / big_s):
                    cost = 0.0
                    for j in ti.static(range(2)):  # the merged line's change at the points removed
                        sj = ws[b + j]
                        line = ux + (wu[d] - ux) * (sj - x) / (ws[d] - x)
                        if sj <= x:
                            line = wu[a] + (ux - wu[a]) * (sj - ws[a]) / (x - ws[a])
                        cost += ti.abs(line - wu[b + j])
                    cost *= ws[d] - ws[a]
                    if best_cost < 0.0 or cost < best_cost:
                        best_cost, best_b, best_k, best_u = cost, b, k, ux
    keep = 1  # no merge keeps Q within the limit (never seen): drop the second interior point
    if best_cost >= 0.0:
        keep = best_b
        ws[keep] = ws[best_b + best_k]
        wr[keep] = wr[best_b + best_k]
        wu[keep] = best_u
    for i in range(keep + 1, m - 1):
        ws[i] = ws[i + 1]
        wu[i] = wu[i + 1]
        wr[i] = wr[i + 1]
    return m - 1


@ti.func
def profile_step(st: ti.template(), dw, k_edge, phi, tol):
    """Advance the profile by one step: the edge K = k_edge, φ = μP_{n+1} > 0, the springs'
    increment c·Δδ = dw (module doc). Returns (Q_{n+1}, whether the whole contact slides)."""
    ws = ti.Vector([0.0] * WORK_POINTS)
    wu = ti.Vector([0.0] * WORK_POINTS)
    wr = ti.Vector([0.0] * WORK_POINTS)
    big_s = k_edge * k_edge
    big_l = 1.5 * phi / k_edge
    # the domain: springs entering at the edge carry w = 0, those past it leave
    n_old = st.prof_m
    m_in = n_old
    for i in range(n_old):
        if i < m_in:
            if st.prof_s[i] < big_s or i == 0:
                ws[i] = st.prof_s[i]
                wu[i] = st.prof_u[i] + dw
            else:  # the first point past the edge: w at the edge, interpolated
                w = (big_s - st.prof_s[i - 1]) / (st.prof_s[i] - st.prof_s[i - 1])
                ws[i] = big_s
                wu[i] = st.prof_u[i - 1] + w * (st.prof_u[i] - st.prof_u[i - 1]) + dw
                m_in = i + 1
    if ws[m_in - 1] < big_s:
        ws[m_in] = big_s
        wu[m_in] = dw
        m_in += 1
    # every spring returned onto its limit: the clamp, with the points where w meets ±W
    tu = ti.Vector([0.0] * WORK_POINTS)
    ts = ti.Vector([0.0] * WORK_POINTS)
    m = 0
    for i in range(m_in):
        if i > 0:
            m = clamped_crossings(ts, tu, m, ws[i - 1], wu[i - 1], ws[i], wu[i], big_l, big_s, tol)
        lim = big_l * (1.0 - ws[i] / big_s)
        m = emit(ts, tu, m, ws[i], ti.min(ti.max(wu[i], -lim), lim), tol)
    for i in range(m):
        wr[i] = ti.sqrt(ts[i])
    while m > PROFILE_POINTS:
        m = merge_pair(ts, tu, wr, m, big_l, big_s)
    q = list_force(ts, tu, wr, 0, m - 1)
    st.prof_m = m
    for i in range(PROFILE_POINTS):
        st.prof_s[i] = ti.select(i < m, ts[i], 0.0)
        st.prof_u[i] = ti.select(i < m, tu[i], 0.0)
    sliding = m == 2 and ti.abs(tu[0]) >= big_l
    return q, sliding
