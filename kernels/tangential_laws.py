"""Tangential force–displacement laws as Taichi functions (1-D scalar forms).

Convention: δ is the total relative tangential displacement, Q the tangential force
in the same sense (Q = K_T δ for a small first step); the force on body i is −Q.

The Vu-Quoc–Zhang TFD (Algorithm 3.1) works on the scalar state
``st.q`` (Q_n), ``st.q_star`` (Q*), ``st.exc`` (sign s of the current excursion,
0 = fresh), ``st.last_dir`` (sign of the last non-zero increment, 0 = none) and
``st.k0`` ((K_T0) at P_n). Our reading of the paper (docs/contact-models.md):

* Q* is recorded at *every* reversal of the increment direction (the paper records
  it only when Q turns from increasing to decreasing, lines 29/57/84);
* the algorithm is run on the signed excursion: with s the sign of Q* at the last
  reversal (or of the first increment of a virgin excursion), it sees s·Q, s·Q*,
  s·Δδ, so that the first-quadrant formulas of Sections 2.1–2.2 apply to every
  quadrant and Q(−δ) = −Q(δ) holds exactly;
* typos fixed: line 101 selects (2.25) when |Δδ| is *greater* than the bound;
  P_1 in (2.19) is P_{n+1}; (2.20)–(2.21) mean K_{T,n};
* a 1/3-power argument ≤ 0 means full sliding: the stiffness is zero and |Q| is
  capped at μP (Coulomb), so no branch returns NaN;
* the paper's formulas assume the first quadrant (Q* ≥ 0, Q between −Q* and Q* while
  unloading), but the μΔP updates of lines 91/96/105 let s·Q* drift below zero, or
  below s·Q, while P falls. A load fraction in (1 − x)^{1/3} is then negative and K_T
  exceeds K_T0: (2.24) gave, in the ratio K_T/K'_T of (2.22), a geometric runaway of Q
  against Δδ up to μP, and (2.1) and (2.15) K_T = 1.05 K_T0 afterwards. Every stiffness
  form takes ⟨x⟩ (:func:`stiffness_factor`), so K_T ≤ K_T0 everywhere and Q no longer rises
  against Δδ; in the paper's domain this changes only (2.13) where P falls and
  0 ≤ Q_n < μ|ΔP|, and (2.24) where 0 ≤ Q* < μ|ΔP| (docs/contact-models.md, item 9);
* the Masing branch from the last turning point Q* runs on to the turning point before it,
  ``st.q_mem``, where that lies beyond −Q* (unloading, constant P) or beyond Q* (reloading after a
  partial unloading), and only then takes the virgin form, so that a partial unloading–reloading
  loop closes (Mindlin–Deresiewicz with Masing's rules; the paper keeps Q* alone, which closes
  only the symmetric ±Q* loops). The paper's varying-P lines have no reloading form: there the
  reloading runs the unloading lines mirrored about zero (:func:`vqz_excursion_step`);
* before the first non-zero Δδ after a (re)set there is no excursion: Q stays 0
  (branch T_NONE) while P changes;
* divisions by a stiffness use a floor, which only matters when that stiffness
  (and the force it multiplies) is zero.
"""
import taichi as ti

from . import slip_profile as sp
from .fastmath import cbrt_pos  # ⟨x⟩^{1/3}: the 1/3-power of the stiffness laws, 0 at full sliding

# tangential-branch codes: the Algorithm 3.1 line that computed Q_{n+1}
T_NONE = 0
T_CONST_INC = 1      # lines 24-27: ΔP = 0, Q increasing, (2.1)+(1.3)
T_CONST_DEC = 2      # lines 28-34: ΔP = 0, Q decreasing, (2.1)+(1.3)
T_PINC_INC = 3       # lines 47-49: ΔP > 0, Q increasing, (2.8)-(2.9)
T_PINC_INC_NS = 4    # lines 50-52: ΔP > 0, Q increasing, (2.10), not simple loading
T_PINC_DEC = 5       # lines 60-62: ΔP > 0, Q decreasing, (2.14)-(2.15)
T_PINC_DEC_NS = 6    # lines 63-65: ΔP > 0, Q decreasing, (2.16), not simple loading
T_PDEC_INC = 7       # lines 78-82: ΔP < 0, Q increasing, (2.11)-(2.13)
T_PDEC_DEC_1 = 8     # lines 87-91: ΔP < 0, Q decreasing, (2.17)-(2.19)
T_PDEC_DEC_2 = 9     # lines 93-96: ΔP < 0, Q decreasing, (2.20)-(2.21)
T_PDEC_DEC_3A = 10   # lines 98-100,104: (2.22)-(2.24)
T_PDEC_DEC_3B = 11   # lines 98,101-102,104: (2.22),(2.23),(2.25)
T_SPRING = 12        # linear / Hertz–Mindlin spring
T_WALTON_BRAUN = 13  # eq. (1.4)
T_PROFILE = 14       # the slip profile (epdem.kernels.slip_profile)
T_SLIDING = 16       # flag added when |Q| was capped at μP
T_RESET = 32         # P = 0: tangential state reset

STIFFNESS_FLOOR = 1e-30  # N/m: far below any real stiffness, and representable in f32


@ti.func
def sign_of(x):
    s = 0.0
    if x > 0.0:
        s = 1.0
    elif x < 0.0:
        s = -1.0
    return s


@ti.func
def reset_tangential(st: ti.template()):
    st.q = 0.0
    st.q_star = 0.0
    st.exc = 0.0
    st.last_dir = 0.0


@ti.func
def note_reversal(st: ti.template(), dd):
    """Record Q* = Q_n at every reversal of the increment direction (our reading of
    lines 29/57/84, extended to both reversals) and set the excursion sign. Returns
    whether Q* was recorded (a reversal, not the first increment of an excursion)."""
    d = sign_of(dd)
    recorded = False
    if d != 0.0 and d != st.last_dir:
        if st.last_dir != 0.0:
            st.q_star = st.q
            recorded = True
        st.exc = sign_of(st.q_star)
        if st.exc == 0.0:
            st.exc = d
        st.last_dir = d
    return recorded


@ti.func
def safe_div(x, k):
    return x / ti.max(k, STIFFNESS_FLOOR)


@ti.func
def stiffness_factor(x):
    """K_T / K_T0 = (1 − ⟨x⟩)^{1/3} for the load fraction x of a stiffness form (eqs. 1.3, 1.4,
    2.1, 2.9, 2.13, 2.15, 2.19, 2.21, 2.23, 2.24): 0 at and beyond full sliding (x ≥ 1), and 1
    where x < 0 (outside the paper's quadrant, or (2.13)/(2.24) when P falls by more than Q_n/μ
    or Q*/μ in one step: module doc), so that K_T ≤ K_T0."""
    return cbrt_pos(1.0 - ti.max(x, 0.0))


@ti.func
def vqz_excursion_step(q, qs, qm, dd, p_n, p_np1, k0n, k0, mu):
    """One step of Algorithm 3.1 in the first-quadrant frame of the excursion.

    q = s·Q_n, qs = s·Q*_{n+1} (after the reversal update), qm = s·Q_mem (the turning point
    before Q*; 0: none), dd = s·Δδ. Returns (s·Q_{n+1}, s·Q*_{n+1} after the μΔP update, branch).

    Reloading after a partial unloading (|Q*| ≤ q < Q_mem, Δδ > 0) while P varies: the Masing
    branch from Q* is the mirror image of an unloading from −Q*, so the varying-P unloading
    lines run in the frame mirrored about zero (m = −1; docs/contact-models.md, item 10).
    """
    m = 1.0
    if p_np1 != p_n and dd > 0.0 and ti.abs(qs) <= q and q < qm:
        m = -1.0
    q = m * q
    qs = m * qs
    dd = m * dd
    dp = p_np1 - p_n
    mdp = mu * dp
    phi = mu * p_np1
    q_new = q
    qs_new = qs
    branch = T_NONE
    if dp == 0.0:  # lines 15-35: P constant, eq. (2.1) with (1.3)
        kt = 0.0
        if dd >= 0.0:
            branch = T_CONST_INC
            # reloading from a partial unloading (|Q*| ≤ Q < Q_mem) stays on the Masing
            # branch from Q* up to the earlier turning point Q_mem, as inside ±Q*
            if ti.abs(q) < ti.abs(qs) or (q >= ti.abs(qs) and q < qm):
                kt = k0 * stiffness_factor((q - qs) / (2.0 * phi))
            else:
                kt = k0 * stiffness_factor(q / phi)
        else:
            branch = T_CONST_DEC
            # |Q| ≤ |Q*| (not <): at the reversal step Q_n = Q* and the unloading
            # form gives K_T = K_T0 (MD); (1 + Q/μP)^{1/3} there would exceed K_T0.
            # At Q = −|Q*| the two forms agree; the Masing branch runs on down to an earlier
            # turning point Q_mem < −|Q*|, where the inner loop closes.
            if q <= ti.abs(qs) and q >= ti.min(-ti.abs(qs), qm):
                kt = k0 * stiffness_factor((qs - q) / (2.0 * phi))
            else:
                kt = k0 * stiffness_factor(-q / phi)
        q_new = q + kt * dd
    elif dp > 0.0:  # lines 37-69: P increasing
        slip_dd = safe_div(mdp, k0n)  # μΔP / (K_T0)_{P=P_n}
        if dd >= 0.0:
            if dd >= slip_dd:  # (2.8) with (2.9)
                kt = k0 * stiffness_factor((q + mdp) / phi)
                q_new = q + mdp + kt * (dd - slip_dd)
                branch = T_PINC_INC
            else:  # (2.10)
                q_new = q + k0n * dd
                branch = T_PINC_INC_NS
        else:
            if -dd >= slip_dd:  # (2.14) with (2.15)
                kt = k0 * stiffness_factor((qs + mdp - (q - mdp)) / (2.0 * phi))
                q_new = q - mdp + kt * (dd + slip_dd)
                branch = T_PINC_DEC
            else:  # (2.16)
                q_new = q + k0n * dd
                branch = T_PINC_DEC_NS
            qs_new = qs + mdp  # line 67
    else:  # lines 71-110: P decreasing (mdp < 0)
        if dd >= 0.0:  # (2.11) with (2.12), (2.13)
            kt = k0 * stiffness_factor(q / phi)
            kt_mid = k0 * stiffness_factor((q + mdp) / phi)
            q_new = q + kt * (dd - safe_div(mdp, k0n) + safe_div(mdp, kt_mid))
            branch = T_PDEC_INC
        else:
            qs_shift = qs + mdp  # Q*_{n+1} + μΔP
            if q <= qs + 2.0 * mdp:  # (2.17) with (2.18), (2.19); P_1 = P_{n+1}
                kt = k0 * stiffness_factor((qs_shift - q) / (2.0 * phi))
                kt_mid = k0 * stiffness_factor((qs_shift - (q - mdp)) / (2.0 * phi))
                q_new = q + kt * (dd + safe_div(mdp, k0n) - safe_div(mdp, kt_mid))
                branch = T_PDEC_DEC_1
            elif q < qs_shift:  # (2.20) with (2.21)
                kt = k0 * stiffness_factor((qs_shift - q) / (2.0 * phi))
                q_new = qs_shift + kt * (dd - safe_div(qs_shift - q, k0n))
                branch = T_PDEC_DEC_2
            else:  # (2.22) with (2.23) and (2.24) or (2.25)
                kt_mid = k0n * stiffness_factor((qs - q - mdp) / (4.0 * mu * p_n))
                bound = ti.abs(safe_div(qs_shift - q, kt_mid))
                kt = k0
                branch = T_PDEC_DEC_3B
                if ti.abs(dd) <= bound:
                    # (2.24): outside the paper's first quadrant (the shifted turning point
                    # drifted below zero) ⟨ ⟩ keeps K_T ≤ (K_T0)_{P_{n+1}}; unguarded,
                    # K_T/K'_T > 1 and Q runs away against Δδ to μP (module doc)
                    kt = k0 * stiffness_factor(qs_shift / phi)
                    branch = T_PDEC_DEC_3A
                q_new = qs_shift + kt * (dd - safe_div(qs_shift - q, kt_mid))
            qs_new = qs_shift  # lines 91, 96, 105
    return m * q_new, m * qs_new, branch


@ti.func
def coulomb_cap(q, phi, branch):
    """|Q| ≤ μP (full sliding)."""
    q_out = q
    b = branch
    if ti.abs(q) > phi:
        q_out = sign_of(q) * phi
        b = branch + T_SLIDING
    return q_out, b


@ti.func
def vqz_tangential(st: ti.template(), dd, p_np1, k0, mu, memory: ti.template()):
    """Vu-Quoc–Zhang TFD, Algorithm 3.1 generalised to both signs of Q (module doc).

    Inputs: Δδ = dd, P_{n+1} = p_np1 and (K_T0)_{P_{n+1}} = k0; P_n and (K_T0)_{P_n}
    come from the state. Updates st.q, st.q_star, st.exc, st.last_dir (and st.q_mem, the
    Masing memory, where ``memory`` compiles it in; without it the law is the same with
    Q_mem = 0); returns the branch code. The elastic TFD of Section 2 is the same
    function with k0 from (2.2).
    """
    branch = T_NONE
    q_mem = 0.0
    if p_np1 <= 0.0 or mu <= 0.0:
        reset_tangential(st)
        if ti.static(memory):
            st.q_mem = 0.0
        branch = T_RESET
    else:
        q_star_before = st.q_star
        reversal = note_reversal(st, dd)
        if ti.static(memory):
            if reversal:
                st.q_mem = q_star_before  # the turning point before the new Q*
            q_mem = st.q_mem
        s = st.exc
        # s = 0: no tangential increment since the (re)set, so Q = Q* = 0 whatever P
        # does. Running (2.11) there would create Q from ΔP alone wherever (K_T0) jumps
        # between P_n and P_{n+1} (end of virgin plastic loading, (3.5) → (3.8)), a
        # phantom force with no excursion line t̂ (module doc).
        if s != 0.0:
            q, qs, b = vqz_excursion_step(s * st.q, s * st.q_star, s * q_mem, s * dd, st.p, p_np1, st.k0, k0, mu)
            q, b = coulomb_cap(q, mu * p_np1, b)
            st.q = s * q
            st.q_star = s * qs
            branch = b
    return branch


@ti.func
def slip_profile_tangential(st: ti.template(), dd, p_np1, k0, k_stick, mu, tol: ti.template()):
    """The VQZ TFD's history as the exact Mindlin–Deresiewicz spring bed (epdem.kernels.slip_profile),
    with K_T0 = k0 and K_stick(a) = k_stick (the edge of the bed) at P_{n+1}: Q_{n+1} from the
    profile after the increment Δδ = dd. Q*, the excursion sign and the last direction are kept as
    for Algorithm 3.1 (the 3-D rule reads them). ``tol``: the relative tolerance below which
    profile points count as collinear."""
    branch = T_PROFILE
    if p_np1 <= 0.0 or mu <= 0.0 or k_stick <= 0.0:
        reset_tangential(st)
        sp.profile_reset(st)
        branch = T_RESET
    else:
        note_reversal(st, dd)
        q, sliding = sp.profile_step(st, dd * (k0 / k_stick), k_stick, mu * p_np1, tol)
        st.q = q
        if sliding:
            branch += T_SLIDING
    return branch


@ti.func
def walton_braun_tangential(st: ti.template(), dd, p_np1, k0, mu):
    """Walton–Braun TFD (eqs. 1.3–1.4) with Q* recorded at every reversal."""
    branch = T_WALTON_BRAUN
    if p_np1 <= 0.0 or mu <= 0.0:
        reset_tangential(st)
        branch = T_RESET
    else:
        note_reversal(st, dd)
        phi = mu * p_np1
        kt = 0.0
        if dd >= 0.0:
            kt = k0 * stiffness_factor(safe_div(st.q - st.q_star, phi - st.q_star))
        else:
            kt = k0 * stiffness_factor(safe_div(st.q_star - st.q, phi + st.q_star))
        q, b = coulomb_cap(st.q + kt * dd, phi, branch)
        st.q = q
        branch = b
    return branch
