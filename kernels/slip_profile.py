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
exactly as the list of its breakpoints (r_i, w_i), 0 = r_0 < … < r_{m−1} = K, w_{m−1} = 0 (r rather
than σ, so that a step takes a square root only for the points it adds): the steps above are
exact on that list (the clamp inserts the points where w meets ±W and drops those on the limit
between them), and Q is exact on it: ∫ w dr is linear in the w_i (segment_weights).

Only the memory is bounded: where a step leaves more than PROFILE_POINTS breakpoints, two
neighbouring ones are merged into one placed so that Q is unchanged (:func:`merge_pair`),
choosing the pair where w bends least. Histories that load and unload along the
Mindlin curves need three to five points (exactly); an impact history, whose springs enter the
contact at a ratio Δδ/ΔP that keeps changing, needs more, and 8 points follow the exact bed
within 0.3 % of max|Q| there (docs/contact-models.md, "Tangential history").

For an elasto-plastic contact the bed spans the NFD's contact radius with the Hertzian limit
shape and the springs' stiffness (E*)^ep/E*: it has the NFD's full-stick stiffness K_T0 and
slides at μP; a jump of (E*)^ep ((3.5) → (3.8)) changes the stiffness of the next increments, not
the force. Below P_Y it is the exact bed of the elastic contact.
"""
import taichi as ti

from .fastmath import cbrt_pos

PROFILE_POINTS = 8  # the breakpoints a contact keeps (16 reals of state, and their count)
WORK_POINTS = 3 * PROFILE_POINTS + 2  # a step's working list: the new edge and ≤ 2 crossings per segment


@ti.func
def segment_weights(r1, r2):
    """(A, B) with ∫ w dr = A w1 + B w2 over a segment from r1 to r2 on which w is linear in σ = r²
    (exact): A = (r2 − r1)(2r2 + r1)/(3(r1 + r2)), B = (r2 − r1)(r2 + 2r1)/(3(r1 + r2))."""
    a, b = 0.0, 0.0
    if r2 > r1:
        c = (r2 - r1) / (3.0 * (r1 + r2))
        a, b = c * (2.0 * r2 + r1), c * (r2 + 2.0 * r1)
    return a, b


@ti.func
def segment_energy(r1, w1, r2, w2):
    """½ ∫ w² dr over one segment, w linear in σ from w1 at r1 to w2 at r2 (w² is of degree 4 in
    r: three-point Gauss–Legendre in r is exact)."""
    e = 0.0
    if r2 > r1:
        s1 = r1 * r1
        mid, half = 0.5 * (r1 + r2), 0.5 * (r2 - r1)
        slope = (w2 - w1) / (r2 * r2 - s1)
        off = 0.7745966692414834 * half  # √(3/5) of the half-width
        for k in ti.static(range(3)):
            r = mid + (k - 1) * off
            weight = 8.0 / 9.0 if k == 1 else 5.0 / 9.0
            w = w1 + slope * (r * r - s1)
            e += weight * w * w
        e *= 0.5 * half
    return e


@ti.func
def profile_reset(st: ti.template()):
    """No springs in contact: the single point (0, 0). The slots past the profile's length are
    kept at zero everywhere, so that a contact's state does not depend on the row's earlier use."""
    st.prof_m = 1
    st.prof_r = ti.Vector.zero(float, PROFILE_POINTS)
    st.prof_w = ti.Vector.zero(float, PROFILE_POINTS)


@ti.func
def profile_anchor(st: ti.template(), q, k_edge, phi):
    """The virgin Cattaneo–Mindlin profile at force 0 ≤ q ≤ φ = μP on a contact of edge K = k_edge:
    w = min(c, W) with c = Λ [1 − (1 − q/φ)^{2/3}] (Q = φ [1 − (1 − c/Λ)^{3/2}]); the power by the
    cube root of fastmath (Vulkan's pow has no f64, and its f32 error grows with the arguments)."""
    big_l = 1.5 * phi / k_edge
    root = cbrt_pos(1.0 - q / phi)
    c = big_l * (1.0 - root * root)
    profile_reset(st)
    st.prof_w[0] = c
    if c < big_l:  # the stuck core ends where the limit falls to c
        st.prof_r[1] = k_edge * ti.sqrt(1.0 - c / big_l)
        st.prof_w[1] = c
        st.prof_r[2] = k_edge
        st.prof_m = 3
    else:
        st.prof_r[1] = k_edge
        st.prof_m = 2


@ti.func
def profile_energy(st, k0):
    """½ ∫ w²/c dr, c = K_T0/K: the elastic energy of the springs (exact for the profile), with
    K_T0 = k0 of the last step and K its edge."""
    e = 0.0
    for i in range(1, st.prof_m):
        e += segment_energy(st.prof_r[i - 1], st.prof_w[i - 1], st.prof_r[i], st.prof_w[i])
    if k0 > 0.0:
        e *= st.prof_r[st.prof_m - 1] / k0
    return e


@ti.func
def emit(ls: ti.template(), lr: ti.template(), lw: ti.template(), m, s, r, w, tol):
    """Append the point (σ, r, w) to the working list; a point that continues the last segment's
    line (or repeats its position) replaces the last point instead. Returns the new length."""
    extend = True
    if m >= 1 and s <= ls[m - 1]:
        extend = False  # the same position: the value is the same (w is continuous)
    elif m >= 2:
        ds0, dw0 = ls[m - 1] - ls[m - 2], lw[m - 1] - lw[m - 2]
        ds1, dw1 = s - ls[m - 2], w - lw[m - 2]
        if ti.abs(dw0 * ds1 - dw1 * ds0) <= tol * (ti.abs(dw0 * ds1) + ti.abs(dw1 * ds0)):
            m -= 1  # collinear: the new point replaces the last
    if extend and m < WORK_POINTS:
        ls[m], lr[m], lw[m] = s, r, w
        m += 1
    return m


@ti.func
def bend(ls: ti.template(), lw: ti.template(), i):
    """Twice the area of the triangle of points i − 1, i, i + 1 in the (σ, w) plane: how far w bends
    at point i (0 where it is straight)."""
    return ti.abs((lw[i] - lw[i - 1]) * (ls[i + 1] - ls[i - 1]) - (lw[i + 1] - lw[i - 1]) * (ls[i] - ls[i - 1]))


@ti.func
def merge_pair(ls: ti.template(), lr: ti.template(), lw: ti.template(), m, big_l, inv_s):
    """Merge two neighbouring interior points b, b + 1 into one, at either's position x, with the
    value that keeps ∫ w dr over (b − 1, b + 2), and so Q, unchanged (∫ is linear in the merged
    value). The pair is the one where w bends least (the sum of the two points' :func:`bend`, as in
    Visvalingam–Whyatt line simplification), the position the one that moves w least there, within
    the limit. Returns the new length."""
    best_b, best_bend = 1, -1.0
    bend_next = bend(ls, lw, 1)
    for b in range(1, m - 2):
        bend_b = bend_next
        bend_next = bend(ls, lw, b + 1)
        if best_bend < 0.0 or bend_b + bend_next < best_bend:
            best_b, best_bend = b, bend_b + bend_next
    b = best_b
    a, d = b - 1, b + 2
    a0, b0 = segment_weights(lr[a], lr[b])
    a1, b1 = segment_weights(lr[b], lr[b + 1])
    a2, b2 = segment_weights(lr[b + 1], lr[d])
    target = a0 * lw[a] + (b0 + a1) * lw[b] + (b1 + a2) * lw[b + 1] + b2 * lw[d]
    keep, value, moved = -1, 0.0, -1.0
    for k in range(2):
        x = b + k  # the position kept
        wx, unit = 0.0, 0.0
        if k == 0:  # kept segment a–b, new b–d
            na, nb = segment_weights(lr[b], lr[d])
            unit = b0 + na
            wx = (target - a0 * lw[a] - nb * lw[d]) / unit
        else:  # new a–(b+1), kept (b+1)–d
            na, nb = segment_weights(lr[a], lr[b + 1])
            unit = nb + a2
            wx = (target - na * lw[a] - b2 * lw[d]) / unit
        if unit > 0.0 and ti.abs(wx) <= big_l * (1.0 - ls[x] * inv_s):
            if moved < 0.0 or ti.abs(wx - lw[x]) < moved:
                keep, value, moved = x, wx, ti.abs(wx - lw[x])
    if keep >= 0:  # else neither position keeps Q within the limit (never seen): point b + 1 is dropped
        ls[b], lr[b], lw[b] = ls[keep], lr[keep], value
    for i in range(b + 1, m - 1):
        ls[i], lr[i], lw[i] = ls[i + 1], lr[i + 1], lw[i + 1]
    return m - 1


@ti.func
def profile_step(st: ti.template(), dw, k_edge, phi, tol):
    """Advance the profile by one step: the edge K = k_edge, φ = μP_{n+1} > 0, the springs'
    increment c·Δδ = dw (module doc). Returns (Q_{n+1}, whether the whole contact slides)."""
    ls = ti.Vector([0.0] * WORK_POINTS)  # the working list: σ, r and w of each point
    lr = ti.Vector([0.0] * WORK_POINTS)
    lw = ti.Vector([0.0] * WORK_POINTS)
    big_s = k_edge * k_edge
    inv_s = 1.0 / big_s
    big_l = 1.5 * phi / k_edge
    n_old = st.prof_m
    m = 0
    s_prev, w_prev, lim_prev = 0.0, 0.0, 0.0  # the last point read, after the increment, unclamped
    for i in range(n_old + 1):  # the stored points, then the new edge
        r, w = k_edge, dw  # past the stored points: the springs that entered at the edge, at c·Δδ
        last = True
        if i < n_old:
            r, w = st.prof_r[i], st.prof_w[i] + dw
            last = False
            if i > 0 and r * r >= big_s:  # the first point at or past the new edge: w there, interpolated
                t = (big_s - s_prev) / (r * r - s_prev)
                r, w = k_edge, w_prev + t * (w - w_prev)
                last = True
        s = r * r
        if last:
            s = big_s
        lim = big_l * (1.0 - s * inv_s)
        if i > 0:  # where the segment from the last point crosses +W or −W, in order along it
            t_up, t_dn = 2.0, 2.0
            e0, e1 = w_prev - lim_prev, w - lim
            if (e0 > 0.0 and e1 < 0.0) or (e0 < 0.0 and e1 > 0.0):
                t_up = e0 / (e0 - e1)
            f0, f1 = w_prev + lim_prev, w + lim
            if (f0 > 0.0 and f1 < 0.0) or (f0 < 0.0 and f1 > 0.0):
                t_dn = f0 / (f0 - f1)
            for _k in range(2):
                t = ti.min(t_up, t_dn)
                side = 1.0 if t == t_up else -1.0
                if t < 1.0:
                    sc = s_prev + t * (s - s_prev)
                    m = emit(ls, lr, lw, m, sc, ti.sqrt(sc), side * big_l * (1.0 - sc * inv_s), tol)
                if side > 0.0:
                    t_up = 2.0
                else:
                    t_dn = 2.0
        m = emit(ls, lr, lw, m, s, r, ti.min(ti.max(w, -lim), lim), tol)
        s_prev, w_prev, lim_prev = s, w, lim
        if last:
            break
    while m > PROFILE_POINTS:
        m = merge_pair(ls, lr, lw, m, big_l, inv_s)
    q = 0.0
    for i in range(m):
        st.prof_r[i], st.prof_w[i] = lr[i], lw[i]
        if i > 0:
            a, b = segment_weights(lr[i - 1], lr[i])
            q += a * lw[i - 1] + b * lw[i]
    for i in range(m, n_old):
        st.prof_r[i], st.prof_w[i] = 0.0, 0.0
    st.prof_m = m
    return q, m == 2 and ti.abs(lw[0]) >= big_l
