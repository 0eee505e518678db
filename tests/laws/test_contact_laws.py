"""Single-contact tests of the contact laws (epdem.kernels.normal_laws, epdem.kernels.tangential_laws).

Everything runs through epdem.kernels.single_contact, i.e. through ContactModel.evaluate, the
function the DEM kernels call. Reference values are written out here in numpy from the
paper's equations (Zhang & Vu-Quoc 2007) and the primary literature (Hertz; Mindlin &
Deresiewicz 1953) so that a wrong kernel cannot agree with itself. Material: the paper's aluminium spheres (epdem.materials "aluminium-paper").

Output columns of the driver: 0 P, 1 Q, 2 Q*, 3 P_max, 4 δ_p (5 δn, 6 δt force-driven);
out_i: 0 normal branch, 1 tangential branch.
"""

import math

import numpy as np
import pytest

from epdem import materials as M
from epdem.kernels import normal_laws as nl
from epdem.kernels import tangential_laws as tl
from epdem.kernels.model_names import MODEL_NAMES

MODELS = MODEL_NAMES  # every registered model (epdem.kernels.laws)
ALGORITHM = "algorithm-3.1"  # the VQZ TFD's history as Algorithm 3.1's branches (the tests of its lines)
MAT, R_I, R_J = M.PRESETS["aluminium-paper"]()
R_STAR = M.effective_radius(R_I, R_J)
SIGMA_Y = MAT.yield_stress
EPS = np.finfo(float).eps


# ----------------------------------------------------------------------------- helpers
class Contact:
    """One SingleContact with the pair constants set, plus the per-contact values."""

    def __init__(self, sc, model, wall=False, m_star=1.0):
        self.sc = sc
        self.pc = M.pair_constants(model, MAT, None if wall else MAT)
        self.r_star = R_I if wall else R_STAR
        self.m_star = m_star
        sc.set_pair(self.pc, self.r_star, m_star)
        self.e_star = self.pc["e_star"]
        self.g_eff = self.pc["g_eff"]
        self.mu = self.pc["mu"]
        # per-contact plastic values (epdem.kernels.pair_table): P_Y ∝ R*², C_a ∝ 1/R*, K_c ∝ 1/R*²
        self.p_y = self.pc["py_hat"] * self.r_star**2
        self.c_a = self.pc["ca_r"] / self.r_star
        self.k_c = self.pc["kc_r2"] / self.r_star**2

    def run(self, overlap, tangential=None):
        overlap = np.ascontiguousarray(overlap, dtype=np.float64)
        tangential = np.zeros_like(overlap) if tangential is None else np.ascontiguousarray(tangential, np.float64)
        out_f = np.zeros((overlap.size, 7))
        out_i = np.zeros((overlap.size, 2), np.int32)
        self.sc.displacement_driven(overlap, tangential, out_f, out_i)
        return out_f, out_i

    def run_force(self, p_hist, q_hist):
        p_hist = np.ascontiguousarray(p_hist, np.float64)
        out_f = np.zeros((p_hist.size, 7))
        out_i = np.zeros((p_hist.size, 2), np.int32)
        self.sc.force_driven(p_hist, np.ascontiguousarray(q_hist, np.float64), out_f, out_i)
        return out_f, out_i

    # host references -------------------------------------------------------
    def hertz(self, delta):
        """P = (4/3) E* √R* δ^{3/2} (Hertz, with δ = 2α: docs/contact-models.md)."""
        return 4.0 / 3.0 * self.e_star * math.sqrt(self.r_star) * np.asarray(delta) ** 1.5

    def hertz_overlap(self, p):
        return (np.asarray(p) / (4.0 / 3.0 * self.e_star * math.sqrt(self.r_star))) ** (2.0 / 3.0)

    def a_e(self, p):
        """Hertz contact radius (eq. 3.1)."""
        return np.cbrt(3.0 * np.asarray(p) * self.r_star / (4.0 * self.e_star))

    def a_ep(self, p, p_plastic=None):
        """a^e(P) + C_a⟨P_plastic − P_Y⟩ (eqs. 1.6, 1.8); P_plastic = P_max on unloading."""
        p_plastic = p if p_plastic is None else p_plastic
        return self.a_e(p) + self.c_a * np.maximum(np.asarray(p_plastic) - self.p_y, 0.0)

    def c_r(self, p):
        """C_R(P) = 1 + K_c⟨P − P_Y⟩ (eq. 1.12)."""
        return 1.0 + self.k_c * np.maximum(np.asarray(p) - self.p_y, 0.0)

    def virgin_overlap(self, p):
        """δn = (a^e + a^p)² / (C_R(P) R*) on virgin loading (eq. 1.10 with δn = 2α)."""
        return self.a_ep(p) ** 2 / (self.c_r(p) * self.r_star)

    def unloading(self, p_max, delta_max):
        """The unloading law documented in epdem.kernels.normal_laws.vqz_unloading_curve and
        docs/contact-models.md ("NFD unloading"): P = (4/3) E* √R_u ⟨δ − δ_p⟩^{3/2},
        R_u = 4 E* (a^ep_max)³ / (3 P_max), δ_p = δ_max − (a^ep_max)²/R_u.
        Returns (k_u, δ_p, a^ep_max)."""
        a = self.a_ep(p_max)
        r_u = 4.0 * self.e_star * a**3 / (3.0 * p_max)
        return 4.0 / 3.0 * self.e_star * np.sqrt(r_u), delta_max - a * a / r_u, a

    def k_t0(self, p):
        """Elastic K_T0 = 8 a G_eff (eq. 2.2 with epdem.materials' G_eff)."""
        return 8.0 * self.a_e(p) * self.g_eff

    def k_t0_unloading(self, p, p_max, law="thornton-radius"):
        """K_T0 once P_max > P_Y, off the virgin curve: eq. (3.7) with (E*)^ep of (3.8), i.e.
        C_R(P_max) · 8 G_eff a, a the contact radius of the unloading law (docs/contact-models.md,
        our reading 3): a^e(P) + a^p_max for ``vqz``; for ``thornton-radius`` (the default) the
        radius a_u = √(R_u (δ − δ_p)) of :meth:`unloading`, = a^ep_max (P/P_max)^{1/3} as
        P = 4E* a_u³/(3 R_u) there."""
        if law == "vqz":
            a = self.a_ep(p, p_max)
        else:
            a = self.a_ep(p_max) * np.cbrt(np.asarray(p) / p_max)
        return 8.0 * a * self.g_eff * self.c_r(p_max)


@pytest.fixture(scope="module")
def contact(single_contact_driver):
    def make(model, wall=False, m_star=1.0, history=None):
        """history: the VQZ TFD's (epdem.kernels.model_names.TANGENTIAL_HISTORIES); None: the default."""
        options = {} if history is None else {"tangential_history": history}
        return Contact(single_contact_driver(model, **options), model, wall, m_star)

    return make


def trapezoid(x, y):
    """∫ y dx along the path (signed increments), trapezoid rule."""
    return float(np.sum(0.5 * np.diff(x) * (y[1:] + y[:-1])))


def trapezoid_error_bound(x, y):
    """Bound on the trapezoid error along a path: per interval the Peano kernel gives
    |E| ≤ (h²/8) ∫|y''|, so |E| ≤ (h_max²/8)·TV(y'). TV(y') is taken as twice the
    sum of the changes of the discrete slopes plus twice the largest slope (covers the
    slope inside the end intervals): a safe over-estimate for the smooth, piecewise
    monotone-slope curves used here."""
    h = np.abs(np.diff(x))
    s = np.diff(y) / np.where(h > 0, np.diff(x), 1.0)
    tv = 2.0 * np.sum(np.abs(np.diff(s))) + 2.0 * np.max(np.abs(s))
    return float(h.max() ** 2 / 8.0 * tv)


def join(*segments, gap=True):
    """Concatenate contact histories; with gap, separate them by one separated step
    (overlap −1) so each segment is a fresh contact."""
    out = []
    for seg in segments:
        out.append(np.asarray(seg, dtype=float))
        if gap:
            out.append(np.array([-1.0]))
    return np.concatenate(out)


def random_history(rng, n, d_scale, t_scale):
    """A long seeded history with many contact breaks: a detrended random walk for the
    overlap (≈ half the steps in contact, a few hundred contacts) and a tangential walk
    with steps of three very different sizes (tiny, medium, sliding)."""
    walk = np.cumsum(rng.normal(0.0, 1.0, n))
    walk -= np.convolve(walk, np.ones(300) / 300, mode="same")
    overlap = d_scale * walk / np.abs(walk).max()
    steps = rng.normal(0.0, 1.0, n) * rng.choice([0.02, 0.3, 3.0], n)
    tangential = np.cumsum(steps)
    tangential *= t_scale / np.abs(np.diff(tangential)).max()
    return overlap, tangential


def slide_to_zero(d_start, t_step, n=200):
    """Overlap falling linearly from d_start through zero while the tangential
    displacement keeps growing by t_step (≫ the slip distance): full sliding, |Q| = μP,
    all the way down to P = 0."""
    overlap = np.linspace(d_start, -0.02 * d_start, n)
    return overlap, t_step * np.arange(n)


# ----------------------------------------------------------------------------- 1. P_Y
def test_yield_force_matches_paper(contact):
    c = contact("elastoplastic")
    p_y = M.yield_force(c.e_star, R_STAR, SIGMA_Y)
    # The paper quotes P_Y = 36.45 N (4 significant figures); 0.1 % is well above the
    # rounding of the quoted value (36.447 → 36.45 is 0.008 %).
    assert abs(p_y / 36.45 - 1.0) < 1e-3
    # the per-contact value used by the kernels is the same formula (rounding only)
    assert c.p_y == pytest.approx(p_y, rel=1e-12)
    # and the kernel switches from Hertz to the plastic branch exactly there:
    # 1e-9 either side of δ_Y is far beyond rounding (1e-16) and far below any P_Y error
    d_y = c.hertz_overlap(p_y)
    _, oi = c.run([d_y * (1.0 - 1e-9), -1.0, d_y * (1.0 + 1e-9)])
    assert oi[0, 0] == nl.N_ELASTIC_VIRGIN and oi[2, 0] == nl.N_PLASTIC_VIRGIN


# ----------------------------------------------------------------------------- 2. virgin NFD
@pytest.fixture(scope="module", params=["pair", "wall"])
def virgin(request, contact):
    """A monotone virgin loading to 3000 N, for the pair and for a sphere on a rigid wall
    (the same preset; R* = R there)."""
    c = contact("elastoplastic", wall=request.param == "wall")
    d_max = c.virgin_overlap(3000.0)
    delta = d_max * np.linspace(0.0, 1.0, 3001)[1:] ** 2  # dense near 0 and through P_Y
    out_f, out_i = c.run(delta)
    return c, delta, out_f, out_i


def test_elastoplastic_is_hertz_below_yield(virgin):
    c, delta, out_f, out_i = virgin
    p = out_f[:, 0]
    below = p <= c.p_y
    assert below.sum() > 50
    assert np.all(out_i[below, 0] == nl.N_ELASTIC_VIRGIN)
    # the same closed form as the reference: only rounding differs (a few ulps)
    np.testing.assert_allclose(p[below], c.hertz(delta[below]), rtol=1e-12, atol=0)


def test_virgin_loading_softer_than_hertz(virgin):
    c, delta, out_f, out_i = virgin
    p = out_f[:, 0]
    above = p > c.p_y
    assert np.all(out_i[above, 0] == nl.N_PLASTIC_VIRGIN)
    band = (p >= 50.0) & (p <= 2600.0)
    assert band.sum() > 1000 and p[band].min() < 51.0 and p[band].max() > 2590.0
    # Softer than Hertz (paper §3.1 item 4, Fig. 2) over the calibrated range 50–2600 N:
    # strictly, with a margin far above the Newton tolerance (1e-13) ...
    assert np.all(p[band] < c.hertz(delta[band]) * (1.0 - 1e-6))
    # ... and never stiffer anywhere above P_Y (at P_Y⁺ the two coincide to first order)
    assert np.all(p[above] <= c.hertz(delta[above]) * (1.0 + 1e-12))


def test_virgin_loading_satisfies_eq_1_10(virgin):
    c, delta, out_f, _ = virgin
    p = out_f[:, 0]
    above = p > c.p_y
    # Newton/bisection stops at |ΔP| ≤ 1e-13 P and dlnδ/dlnP ≈ 2/3..1, so δ(P) is met to
    # ~1e-13; 1e-10 leaves room for the rounding of the residual evaluation.
    np.testing.assert_allclose(c.virgin_overlap(p[above]), delta[above], rtol=1e-10, atol=0)
    # the history follows the virgin curve: P_max = P and δ_p from the unloading law
    np.testing.assert_array_equal(out_f[:, 3], p)
    _, d_p, _ = c.unloading(p[above], delta[above])
    np.testing.assert_allclose(out_f[above, 4], d_p, rtol=0, atol=1e-12 * delta.max())


# ----------------------------------------------------------------------------- 3. NFD unloading
def test_unloading_reloading_and_permanent_overlap(contact):
    c = contact("elastoplastic")
    d_max = c.virgin_overlap(1500.0)  # history A's P_max
    k_u, d_p, a_max = c.unloading(1500.0, d_max)  # only to place the grids; checked below
    n = 400
    load = d_max * np.linspace(0.0, 1.0, n + 1)[1:]
    hold = np.array([d_max])
    unload = np.linspace(d_max, 0.3 * d_p, n + 1)[1:]
    below = np.linspace(0.3 * d_p, 0.1 * d_p, 20)[1:]  # P = 0, still in contact
    reload = np.concatenate([below[::-1][1:], unload[::-1], [d_max]])  # same grid back up to δ_max
    beyond = d_max * np.linspace(1.0, 1.2, 41)[1:]
    down = np.linspace(1.2 * d_max, 1e-3 * d_max, 50)
    overlap = np.concatenate([load, hold, unload, below, reload, beyond, down, [0.0, 1e-3 * d_max]])
    out_f, out_i = c.run(overlap)
    p, p_max_col, d_p_col, bn = out_f[:, 0], out_f[:, 3], out_f[:, 4], out_i[:, 0]
    i_hold = n
    i_unload = slice(n + 1, 2 * n + 1)
    i_below = slice(2 * n + 1, 2 * n + 1 + below.size)
    i_reload = slice(i_below.stop, i_below.stop + reload.size)
    i_beyond = slice(i_reload.stop, i_reload.stop + beyond.size)

    p_max = p[n - 1]
    k_u, d_p, a_max = c.unloading(p_max, d_max)
    # continuity at P_max: the unloading curve passes through (δ_max, P_max); R_u is chosen
    # for that, so only rounding of k_u (δ_max − δ_p)^{3/2} remains (1e-12)
    assert p[i_hold] == pytest.approx(p_max, rel=1e-12)
    # permanent overlap δ_p = δ_max − (a^ep_max)²/R_u (rounding: 1e-12 of δ_max)
    assert d_p_col[i_hold] == pytest.approx(d_p, abs=1e-12 * d_max)
    assert 0.0 < d_p < d_max
    # unloading follows P = k_u ⟨δ − δ_p⟩^{3/2} (same formula, rounding only) and the
    # history (P_max, δ_p) is frozen from the hold step to the end of the reloading
    frozen = slice(i_hold, i_reload.stop)
    assert np.all(p_max_col[frozen] == p_max_col[i_hold]) and np.all(d_p_col[frozen] == d_p_col[i_hold])
    ref = k_u * np.maximum(overlap[i_unload] - d_p, 0.0) ** 1.5
    np.testing.assert_allclose(p[i_unload], ref, rtol=0, atol=1e-12 * p_max)
    # zero force at (and below) δ_p, but the contact lives on with its normal history
    pos = overlap[i_unload] > d_p_col[i_hold]
    assert np.all(bn[i_unload][pos] == nl.N_UNLOADING)
    assert np.all(p[i_below] == 0.0) and np.all(bn[i_below] == nl.N_BELOW_PERMANENT)
    # initial unloading stiffness 2 E* a^ep_max (the documented property of the law);
    # one-sided difference with h = 1e-6 (δ_max − δ_p): truncation ≈ h/(4(δ_max − δ_p))
    h = 1e-6 * (d_max - d_p)
    f2, _ = c.run([d_max, d_max - h])
    assert (f2[0, 0] - f2[1, 0]) / h == pytest.approx(2.0 * c.e_star * a_max, rel=1e-5)
    # reloading below δ_max retraces the unloading curve (same δ, same history: identical)
    back = p[i_reload][-unload.size - 1 : -1][::-1]
    np.testing.assert_array_equal(back, p[i_unload])
    assert np.all(np.isin(bn[i_reload][:-1], (nl.N_UNLOADING, nl.N_BELOW_PERMANENT)))
    # (at δ_max itself the unloading curve meets P_max to rounding and may count as virgin)
    assert bn[i_reload][-1] in (nl.N_UNLOADING, nl.N_PLASTIC_VIRGIN)
    # ... and rejoins the virgin curve at (δ_max, P_max): beyond it the virgin branch,
    # eq. (1.10) again (tolerance as in test_virgin_loading_satisfies_eq_1_10)
    assert p[i_reload][-1] == pytest.approx(p_max, rel=1e-12)
    assert np.all(bn[i_beyond] == nl.N_PLASTIC_VIRGIN) and np.all(p[i_beyond] > p_max)
    np.testing.assert_allclose(c.virgin_overlap(p[i_beyond]), overlap[i_beyond], rtol=1e-10)
    # the contact ends only at overlap ≤ 0; the next contact starts a fresh virgin curve
    assert bn[-3] in (nl.N_UNLOADING, nl.N_BELOW_PERMANENT) and p_max_col[-3] > 0.0
    assert bn[-2] == nl.N_SEPARATED and np.all(out_f[-2, :5] == 0.0)
    assert bn[-1] == nl.N_ELASTIC_VIRGIN and p[-1] == pytest.approx(c.hertz(1e-3 * d_max), rel=1e-12)


# ----------------------------------------------------------------------------- 4. energy
def test_no_energy_gain_in_cycles_through_the_permanent_overlap(contact):
    c = contact("elastoplastic")
    d_max = c.virgin_overlap(1500.0)
    _, d_p, _ = c.unloading(1500.0, d_max)  # placement only (P_max ≈ 1500 N)
    # slow cycles: virgin to δ_max, then closed loops δ_lo → δ_hi → δ_lo with δ_lo < δ_p
    # (through the P = 0 stretch) on different, non-nested grids down and up
    lo_hi = [(0.5 * d_p, d_max), (0.8 * d_p, 1.2 * d_p), (0.95 * d_p, 1.02 * d_p), (0.0 + 1e-3 * d_p, d_max)]
    legs = [d_max * np.linspace(0.0, 1.0, 701)[1:]]
    loops = []
    start = legs[0][-1]
    for lo, hi in lo_hi:
        down1 = np.linspace(start, lo, 613)[1:]
        up = np.linspace(lo, hi, 977)[1:]
        down2 = np.linspace(hi, lo, 541)[1:]
        loops.append((sum(x.size for x in legs) + down1.size - 1, up.size + down2.size))
        legs += [down1, up, down2]
        start = lo
    overlap = np.concatenate(legs)
    out_f, out_i = c.run(overlap)
    assert np.all(out_i[:, 0] > 0)  # one contact throughout
    p = out_f[:, 0]
    for k0, m in loops:
        x, y = overlap[k0 : k0 + m + 1], p[k0 : k0 + m + 1]
        assert x[0] == x[-1]
        work = trapezoid(x, y)  # ∮ P dδ of a closed loop: exactly 0 for an elastic curve
        tol = trapezoid_error_bound(x, y) + 10 * m * EPS * p.max() * np.ptp(x)
        assert work >= -tol, f"energy gained in loop {x.min():.3e}..{x.max():.3e}: {work} J (tol {tol})"
        assert abs(work) <= tol
    # and the whole path (virgin + loops) dissipates: W ≥ W_virgin − W_unloading > 0
    assert trapezoid(overlap, p) > 0.1 * trapezoid(legs[0], p[: legs[0].size])


# ----------------------------------------------------------------------------- 5. MD closed forms
def _md_run(c, d0, amp_fraction, n):
    """Constant overlap d0 (so P is constant and ΔP = 0 exactly after the first step);
    tangential 0 → A (n steps) → −A (2n) → A (2n), A = amp_fraction·3φ/(2K_T0).
    Returns (δt, out_f, out_i, φ, K_T0, A, slices of the three legs)."""
    p = float(c.hertz(d0))
    phi, k0 = c.mu * p, c.k_t0(p)
    amp = amp_fraction * 1.5 * phi / k0  # fraction of the full-sliding displacement 3φ/(2K_T0)
    t1 = np.linspace(0.0, amp, n + 1)
    t2 = np.linspace(amp, -amp, 2 * n + 1)[1:]
    t3 = np.linspace(-amp, amp, 2 * n + 1)[1:]
    tg = np.concatenate([t1, t2, t3])
    out_f, out_i = c.run(np.full(tg.size, d0), tg)
    return tg, out_f, out_i, phi, k0, amp, (slice(0, n + 1), slice(n + 1, 3 * n + 1), slice(3 * n + 1, 5 * n + 1))


def md_virgin(x, phi, k0):
    """Inverse of δ(Q) = (3φ/(2K_T0))[1 − (1 − Q/φ)^{2/3}] (Mindlin & Deresiewicz 1953, φ = μP)."""
    return phi * (1.0 - (1.0 - 2.0 * k0 * x / (3.0 * phi)) ** 1.5)


def md_unload(x, x_star, q_star, phi, k0):
    """Inverse of δ(Q) = δ* − (3φ/K_T0)[1 − (1 − (Q* − Q)/(2φ))^{2/3}] (Mindlin & Deresiewicz 1953)."""
    return q_star - 2.0 * phi * (1.0 - (1.0 - k0 * (x_star - x) / (3.0 * phi)) ** 1.5)


def test_mindlin_deresiewicz_constant_p_converges(contact):
    c = contact("elastic", history=ALGORITHM)
    d0 = 1e-4
    errors = []
    for n in (200, 400):
        tg, out_f, out_i, phi, k0, amp, (s1, s2, s3) = _md_run(c, d0, 0.7, n)
        q = out_f[:, 1]
        assert np.all(out_f[:, 0] == out_f[0, 0])  # P constant, ΔP = 0 exactly
        assert set(out_i[1:, 1].tolist()) == {tl.T_CONST_INC, tl.T_CONST_DEC}
        q_star = md_virgin(amp, phi, k0)
        # Masing: unloading over 2A from Q* ends at −Q*, reloading mirrors unloading
        ref = np.concatenate([
            md_virgin(tg[s1], phi, k0),
            md_unload(tg[s2], amp, q_star, phi, k0),
            -md_unload(-tg[s3], amp, q_star, phi, k0),
        ])
        errors.append(np.array([np.abs(q[s] - ref[s]).max() for s in (s1, s2, s3)]) / phi)
        # Q* is recorded at the reversal step: the force of the turning point
        i_rev = s2.start
        assert out_f[i_rev, 2] == q[i_rev - 1]
    e200, e400 = errors
    # (1.3) is an explicit first-order update, so the error is C/n (φ units); measured
    # C ≈ 0.17 on every leg. C ≤ 1 leaves margin but catches any O(1) formula error (which
    # would not shrink with n) ...
    assert np.all(e200 * 200 <= 1.0) and np.all(e400 * 400 <= 1.0)
    # ... and halving the step must at least nearly halve the error (first order gives 2)
    assert np.all(e200 / e400 >= 1.8), (e200, e400)


def test_slip_profile_is_exact_at_constant_p(contact):
    """The slip profile (the default history) is the Mindlin–Deresiewicz bed itself: the virgin
    curve, the unloading and the Masing reloading to round-off at any step size, and a partial
    unloading–reloading loop closes on its upper turning point (Masing's rules) cycle after cycle."""
    c = contact("elastic")
    tg, out_f, out_i, phi, k0, amp, (s1, s2, s3) = _md_run(c, 1e-4, 0.7, 50)
    q = out_f[:, 1]
    q_star = md_virgin(amp, phi, k0)
    ref = np.concatenate([md_virgin(tg[s1], phi, k0), md_unload(tg[s2], amp, q_star, phi, k0),
                          -md_unload(-tg[s3], amp, q_star, phi, k0)])
    assert set(out_i[1:, 1].tolist()) == {tl.T_PROFILE}
    assert np.abs(q - ref).max() <= 1e-12 * phi
    tg, q, phi, k0, d1, returns = _partial_cycles(c, 1e-4, 20)
    q1 = md_virgin(d1, phi, k0)
    q_low = md_unload(tg[returns[0] - 20], d1, q1, phi, k0)
    assert np.abs(q[returns] - q1).max() <= 1e-12 * phi
    assert np.abs(q[returns - 20] - q_low).max() <= 1e-12 * phi


def _partial_cycles(c, d0, n, cycles=20):
    """Constant overlap d0: virgin loading to Q1 = φ/2, then `cycles` partial cycles, each an
    unloading and a reloading over 0.05 φ/K_T0 of displacement (n steps a leg). Returns the
    displacements, Q, φ, K_T0, δ1 and the step index of every return to δ1."""
    p = float(c.hertz(d0))
    phi, k0 = c.mu * p, c.k_t0(p)
    d1 = 1.5 * phi / k0 * (1.0 - 0.5 ** (2.0 / 3.0))  # md_virgin(d1) = φ/2
    amp = 0.05 * phi / k0
    legs = [np.linspace(0.0, d1, 4 * n + 1)]
    for _ in range(cycles):
        legs += [np.linspace(d1, d1 - amp, n + 1)[1:], np.linspace(d1 - amp, d1, n + 1)[1:]]
    tg = np.concatenate(legs)
    out_f, _ = c.run(np.full(tg.size, d0), tg)
    returns = 4 * n + 2 * n * np.arange(1, cycles + 1)
    return tg, out_f[:, 1], phi, k0, d1, returns


def test_partial_unloading_reloading_loops_close_at_constant_p(contact):
    """Mindlin–Deresiewicz with Masing's rules: after a partial unloading from Q1 the reloading
    curve is the Masing branch from the lower turning point, which meets Q1 again exactly at δ1
    (docs/contact-models.md, the constant-P memory). Without the memory of Q1 the reloading took
    the virgin form, and 20 such cycles brought the upper turning point from 0.5 to 0.350 μP."""
    c = contact("elastic", history=ALGORITHM)
    errors = []
    for n in (50, 100):
        tg, q, phi, k0, d1, returns = _partial_cycles(c, 1e-4, n)
        q1 = md_virgin(d1, phi, k0)
        lows = returns - n
        q_low = md_unload(tg[lows[0]], d1, q1, phi, k0)
        # every cycle returns to Q1 and to the same lower turning point (MD: exactly; here to
        # the first-order error of the explicit update, C/n in φ units; measured C = 0.0127,
        # 0.1 leaves margin; without the memory err·n was 7.5 at n = 50)
        err = max(np.abs(q[returns] - q1).max(), np.abs(q[lows] - q_low).max()) / phi
        errors.append(err)
        assert err * n <= 0.1
        # the loops do not drift: the 20th return is where the first was, to round-off
        assert abs(q[returns[-1]] - q[returns[0]]) <= 1e-12 * phi
    assert errors[0] / errors[1] >= 1.8, errors  # first order: the error halves with the step


# ----------------------------------------------------------------------------- 6. β table
BETA_TABLE = {0.5: 0.9456, 0.8: 0.8867, 0.9: 0.8530, 0.95: 0.8278}


def test_tangential_restitution_table(contact):
    """β of eq. (4.1) in the text's reading β = √(unloading area / loading area) for a
    displacement-driven constant-P loop 0 → Q* → 0, integrated over the Mindlin–Deresiewicz curves
    above (β depends only on Q*/μP)."""
    c = contact("elastic")
    d0, n = 1e-4, 2000
    p = float(c.hertz(d0))
    phi, k0 = c.mu * p, c.k_t0(p)
    segs_t, segs_d, idx = [], [], []
    k = 0
    for r in BETA_TABLE:
        x_star = 1.5 * phi / k0 * (1.0 - (1.0 - r) ** (2.0 / 3.0))  # δ(Q*) virgin (md_virgin)
        x_zero = x_star - 3.0 * phi / k0 * (1.0 - (1.0 - r / 2.0) ** (2.0 / 3.0))  # Q = 0 on unloading
        t = np.concatenate([np.linspace(0.0, x_star, n + 1), np.linspace(x_star, x_zero - 0.05 * x_star, n + 1)[1:]])
        segs_t += [t, [0.0]]
        segs_d += [np.full(t.size, d0), [-1.0]]
        idx.append((k, k + n, k + t.size))
        k += t.size + 1
    tg, ov = np.concatenate(segs_t), np.concatenate(segs_d)
    out_f, _ = c.run(ov, tg)
    q = out_f[:, 1]
    for (i0, i_star, i_end), (r, beta_ref) in zip(idx, BETA_TABLE.items()):
        x_l, q_l = tg[i0 : i_star + 1], q[i0 : i_star + 1]
        x_u, q_u = tg[i_star:i_end], q[i_star:i_end]
        j = int(np.argmax(q_u <= 0.0))  # first step past Q = 0; cut at the linear crossing
        assert j > 0
        x_c = x_u[j - 1] + (x_u[j] - x_u[j - 1]) * q_u[j - 1] / (q_u[j - 1] - q_u[j])
        loading = trapezoid(x_l, q_l)
        unloading = -(trapezoid(x_u[:j], q_u[:j]) + 0.5 * (x_c - x_u[j - 1]) * q_u[j - 1])
        beta = math.sqrt(unloading / loading)
        # 0.2 %: the table is given to 4 digits (≤ 6e-5 relative) and the explicit step plus
        # trapezoid sums err by ~1e-4 at n = 2000 steps per leg (measured)
        assert beta == pytest.approx(beta_ref, rel=2e-3), (r, beta)
        assert beta < 1.0


# ----------------------------------------------------------------------------- 7-8. random histories
@pytest.fixture(scope="module", params=MODELS)
def random_runs(request, contact):
    """Per model: three seeded random walks (coarse, fine, tiny tangential steps) of
    60 000 steps each, plus sliding-to-zero segments, run as one history of ≈ 5800
    separate contacts (each a fresh random history); run with the tangential history and
    with its negative."""
    c = contact(request.param)
    rng = np.random.default_rng(20240611)
    ovs, tgs = [], []
    for d_scale, t_scale in ((2e-4, 2e-7), (2e-5, 1e-8), (1e-4, 1e-9)):
        o, t = random_history(rng, 60_000, d_scale, t_scale)
        ovs.append(o)
        tgs.append(t + (tgs[-1][-1] if tgs else 0.0))
    for d_start in (1e-4, 3e-5, 2e-6):  # plastic, plastic, elastic range
        o, t = slide_to_zero(d_start, 1e-6)
        ovs.append(o)
        tgs.append(t + tgs[-1][-1])
    ov, tg = np.concatenate(ovs), np.concatenate(tgs)
    out = c.run(ov, tg)
    mirrored = c.run(ov, -tg)
    return c, ov, tg, out, mirrored


def test_antisymmetry_in_tangential_displacement(random_runs):
    c, ov, tg, (f, i), (fm, im) = random_runs
    # Q(−δ) = −Q(δ) exactly: the laws see Δδ along the line t̂ (= ±x here), so the
    # mirrored history runs the same arithmetic and only t̂ (hence Q) changes sign.
    np.testing.assert_array_equal(fm[:, 1], -f[:, 1])
    np.testing.assert_array_equal(fm[:, 2], -f[:, 2])  # Q* too (written in x, like Q)
    np.testing.assert_array_equal(fm[:, 0], f[:, 0])
    np.testing.assert_array_equal(im, i)


def test_coulomb_limit_and_finite_outputs(random_runs):
    c, ov, tg, (f, i), _ = random_runs
    assert np.all(np.isfinite(f))
    p, q = f[:, 0], f[:, 1]
    assert np.all(p >= 0.0)
    # |Q| ≤ μP: the cap writes ±μP or rescales by μP/|Q|, i.e. a few ulps at most
    assert np.all(np.abs(q) <= c.mu * p * (1.0 + 1e-12))
    starts = np.sum((ov[1:] > 0) & (ov[:-1] <= 0))
    assert starts > 3000  # thousands of contact breaks and fresh contacts
    sliding = np.abs(q) >= c.mu * p * (1.0 - 1e-12)
    assert np.sum(sliding & (p > 0)) > 100
    # steps that go through P → 0 while sliding: a sliding step followed by P = 0, after
    # which Q = 0 (contact ended, or tangential reset at P = 0 inside the contact)
    through_zero = sliding[:-1] & (p[:-1] > 0) & (p[1:] == 0.0)
    assert through_zero.sum() >= 3
    assert np.all(q[1:][through_zero] == 0.0)
    if c.pc["py_hat"] > 0:  # elasto-plastic: P = 0 inside the contact resets Q only
        reset = (i[:, 0] == nl.N_BELOW_PERMANENT)
        assert reset.sum() > 0 and np.all(i[reset, 1] == tl.T_RESET) and np.all(q[reset] == 0.0)


def test_tangential_force_never_runs_against_the_motion(random_runs):
    """ΔQ against Δδ is bounded by 2μ|ΔP| + rounding.

    With P fixed every branch has K_T ≥ 0, so Q moves with Δδ. A change of P can move Q
    the other way only through the μΔP terms of Sections 2.2.1–2.2.4 (the equivalent
    turning point shifts by μΔP) and through the Coulomb limit μP (also μΔP): at most
    2μ|ΔP|. This guards the runaway of (2.22)/(2.24) once s·Q* drifts below zero (fixed in
    epdem.kernels.tangential_laws, see test_no_runaway_when_q_star_drifts_below_zero).

    Exempt: the step where an elasto-plastic contact leaves the virgin plastic curve.
    There K_T0 jumps from (3.5) to (3.8) by (a^ep/a^e)³ (≈ 3 at 3000 N), which is in the
    paper's choice of K_T0 by the sign of ΔP; (2.22) mixes (K_T0)_{P_n} and (K_T0)_{P_n+1}
    and so moves Q against Δδ by up to ≈ ((a^ep/a^e)³ − 1)·2μ|ΔP| for that one step.
    """
    c, ov, tg, (f, i), _ = random_runs
    p, q = f[:, 0], f[:, 1]
    dq, dp, dx = np.diff(q), np.diff(p), np.diff(tg)
    against = -dq * np.sign(dx)
    allowed = 2.0 * c.mu * np.abs(dp) + 1e-12 * c.mu * p.max()
    leaves_virgin = (i[:-1, 0] == nl.N_PLASTIC_VIRGIN) & (i[1:, 0] != nl.N_PLASTIC_VIRGIN)
    bad = (against > allowed) & ~leaves_virgin
    assert not bad.any(), np.flatnonzero(bad)[:10]


def test_no_runaway_when_q_star_drifts_below_zero(contact):
    """Loading with P and Q rising, then the tangential displacement creeps back while P
    falls a lot. The μΔP updates of lines 91/96/105 drive the (signed) Q* below zero; the
    paper's (2.24) then gave K_T > K_T0 and Q ran *up* to +μP although the displacement was
    decreasing (found by these tests; fixed with ⟨Q*_{n+1} + μΔP⟩ in (2.24)). Neither effect
    can raise Q here: Δδ < 0 unloads and ΔP < 0 only shrinks the Coulomb limit."""
    for model in ("elastic", "elastoplastic"):
        c = contact(model, history=ALGORITHM)
        n, d0 = 1000, 1e-4
        load = np.linspace(0.0, d0, n + 1)[1:]
        d_end = 0.2 * d0
        if model == "elastoplastic":  # fall along the (stiffer) unloading curve instead
            p_max = c.run(load)[0][-1, 0]
            d_p = c.unloading(p_max, d0)[1]
            d_end = d_p + 0.2 * (d0 - d_p)
        ov = np.concatenate([load, np.linspace(d0, d_end, n + 1)[1:]])
        tg = np.concatenate([np.linspace(0.0, 1e-5, n + 1)[1:], 1e-5 - np.linspace(0.0, 2e-7, n + 1)[1:]])
        f, i = c.run(ov, tg)
        p, q = f[:, 0], f[:, 1]
        assert np.all(np.diff(p[n:]) < 0) and p[-1] < 0.5 * p[n - 1]
        assert np.any(f[n:, 2] < 0.0)  # the drift into the other quadrant does happen
        # While Δδ < 0 and ΔP < 0, Q may rise only as fast as a shrinking Coulomb limit
        # lifts a force sliding at −μP (μ|ΔP| per step; rounding allowance 1e-12 μP_max),
        # and never above the turning value. Unfixed, Q rose by several μ|ΔP| per step, to +μP.
        # (elasto-plastic: from the step after the reversal, which is also the step that
        # leaves the virgin curve; there K_T0 jumps from (3.5) to (3.8), see
        # test_tangential_force_never_runs_against_the_motion)
        k = n if model == "elastoplastic" else n - 1
        dq, dp = np.diff(q[k:]), np.diff(p[k:])
        assert np.all(dq <= c.mu * np.abs(dp) + 1e-12 * c.mu * p.max()), model
        assert q[k + 1 :].max() <= q[k]
        assert np.all(np.abs(q) <= c.mu * p * (1 + 1e-12))


def test_stiffness_bound_after_q_star_drifts(contact):
    """Loading, then P falls a lot while the tangential displacement creeps back: the μΔP updates
    of lines 91/96/105 push Q* below Q (the drift of the test above). The displacement then keeps
    decreasing with P held (ΔP = 0, eq. 2.1) or rising slowly (eqs. 2.14–2.16). The unloading
    form's (Q* − Q)/(2μP) is negative there, and (2.1) gave K_T = 1.05 K_T0 (found in review);
    the distances from the turning point take ⟨ ⟩ as (2.24) does, so K_T ≤ K_T0 holds as
    everywhere else: per step |ΔQ| ≤ K_T0(P_{n+1}) |Δδ| + μ|ΔP| ((2.14)–(2.16): Q moves by at most
    μΔP plus K_T times the increment). Allowance: 1e-12 μP_max of rounding (ΔQ ~ 1e-4 μP here)."""
    c = contact("elastic", history=ALGORITHM)
    n, d0 = 200, 1e-4
    load_ov, load_tg = np.linspace(0.0, d0, n + 1)[1:], np.linspace(0.0, 1e-5, n + 1)[1:]
    fall_ov, fall_tg = np.linspace(d0, 0.5 * d0, n + 1)[1:], 1e-5 - np.linspace(0.0, 2e-8, n + 1)[1:]
    for rise, back, branch in ((0.0, 1e-9, tl.T_CONST_DEC), (1e-10, 1e-8, tl.T_PINC_DEC)):
        ov = np.concatenate([load_ov, fall_ov, 0.5 * d0 + rise * np.arange(1, n + 1)])
        tg = np.concatenate([load_tg, fall_tg, fall_tg[-1] - back * np.arange(1, n + 1)])
        f, i = c.run(ov, tg)
        p, q, q_star = f[:, 0], f[:, 1], f[:, 2]
        k = 2 * n - 1  # the last step of the fall
        assert q_star[k] < q[k]  # the premise: Q above its shifted turning point
        assert branch in i[k + 1:, 1]
        dq, dx, dp = np.diff(q[k:]), np.diff(tg[k:]), np.diff(p[k:])
        bound = c.k_t0(p[k + 1:]) * np.abs(dx) + c.mu * np.abs(dp)
        assert np.all(np.abs(dq) <= bound + 1e-12 * c.mu * p.max()), (rise, (np.abs(dq) / bound).max())


# ----------------------------------------------------------------------------- 9. four quadrants
@pytest.mark.parametrize("history", ["slip-profile", ALGORITHM])
def test_four_quadrants_stiffness_bound_and_mirror(contact, history):
    n = 400
    for model in ("elastic", "elastoplastic"):
        c = contact(model, history=history)
        if model == "elastic":
            d_hold = 1e-4
            pre = np.zeros(0)
            p_hold = float(c.hertz(d_hold))
            k0 = c.k_t0(p_hold)
        else:
            # plastic P_max, then hold on the unloading curve (ΔP = 0 exactly there)
            d_max = c.virgin_overlap(2600.0)
            pre = d_max * np.linspace(0.0, 1.0, 201)[1:]
            p_max = c.run(pre)[0][-1, 0]
            k_u, d_p, _ = c.unloading(p_max, d_max)
            d_hold = d_p + 0.6 * (d_max - d_p)
            p_hold = k_u * (d_hold - d_p) ** 1.5
            k0 = c.k_t0_unloading(p_hold, p_max)
        phi = c.mu * p_hold
        amp = 0.7 * 1.5 * phi / k0  # 70 % of the full-sliding displacement 3φ/(2K_T0)
        # start negative: 0 → −A (virgin), −A → +A, +A → −A (the symmetric loop), then
        # −A → +0.4A (partial), +0.4A → −1.2A (past the old turning point −A, where it
        # rejoins the virgin curve), −1.2A → +A; each leg 2n equal steps
        turns = [0.0, -amp, amp, -amp, 0.4 * amp, -1.2 * amp, amp]
        legs_t = [np.linspace(a, b, 2 * n + 1)[1:] for a, b in zip(turns[:-1], turns[1:])]
        tg = np.concatenate([np.zeros(pre.size + 1)] + legs_t)
        ov = np.concatenate([pre, np.full(tg.size - pre.size, d_hold)])
        f, _ = c.run(ov, tg)
        fm, _ = c.run(ov, -tg)
        held = slice(pre.size, None)  # first held step (δt = 0), then the six legs
        p, q, q_star = f[held, 0], f[held, 1], f[held, 2]
        assert np.all(p == p[0]) and p[0] == pytest.approx(p_hold, rel=1e-12)
        dq, dx = np.diff(q), np.diff(tg[held])
        # K_T ≤ K_T0 and K_T ≥ 0 in every quadrant (the Coulomb cap only lowers |ΔQ|);
        # 1e-12: rounding of Q (~1e3 N) relative to K_T0 Δδ (~1 N) is ~1e-13
        assert np.all(dq * np.sign(dx) >= -1e-12 * phi)
        assert np.all(np.abs(dq) <= k0 * np.abs(dx) * (1.0 + 1e-12) + 1e-12 * phi)
        # at each reversal the stiffness restarts at exactly K_T0 (MD; for the elasto-plastic
        # contact this also checks our K_T0 reading, (3.7) with (3.8)): Algorithm 3.1's explicit
        # step takes K_T0 itself, the profile the exact Masing step 2 Q_virgin(|Δδ|/2)
        rev = np.flatnonzero(np.sign(dx[1:]) != np.sign(dx[:-1])) + 1
        rev = rev[np.abs(q[rev]) < phi * (1.0 - 1e-9)]
        assert rev.size >= 4
        first = k0 * np.abs(dx[rev]) if history == ALGORITHM else 2.0 * md_virgin(0.5 * np.abs(dx[rev]), phi, k0)
        np.testing.assert_allclose(np.abs(dq[rev]), first, rtol=1e-9)
        # mirror: the history starting positive is the exact negative, all four quadrants
        np.testing.assert_array_equal(fm[:, 1], -f[:, 1])
        # point symmetry of the ±A loop: the reloading leg from the negative turning point
        # (−A → +A) against the negated unloading leg (+A → −A) at mirrored displacements.
        # They start from turning forces that differ by the O(h) Euler drift, so the
        # tolerance is the first-order error bound of test 5 (≤ φ/n per leg, two legs).
        legs = np.split(q[1:], 6)
        np.testing.assert_allclose(legs[1], -legs[2], atol=2.0 / n * phi, rtol=0)
        # the negative virgin excursion (leg 0) leaves Q* = 0; Q* is set at the reversal
        assert np.all(q_star[: 2 * n + 1] == 0.0) and q_star[2 * n + 1] == q[2 * n]


@pytest.mark.parametrize("history", ["slip-profile", ALGORITHM])
def test_negative_virgin_loading_under_rising_p(contact, history):
    """Virgin excursion towards −x while P rises: exactly the negative of the positive one,
    with Q* untouched (the literal Algorithm 3.1 records Q* = Q_n at the first decreasing
    step and pushes it by μΔP every step after, line 67)."""
    c = contact("elastic", history=history)
    n = 300
    ov = np.linspace(0.0, 1e-4, n + 1)[1:]
    tg = np.linspace(0.0, 1e-5, n + 1)[1:]
    f, _ = c.run(ov, tg)
    fm, _ = c.run(ov, -tg)
    np.testing.assert_array_equal(fm[:, 1], -f[:, 1])
    assert np.all(fm[:, 2] == 0.0) and np.all(fm[:, 1] <= 0.0) and fm[-1, 1] < 0.0


@pytest.mark.parametrize("history", ["slip-profile", ALGORITHM])
def test_no_tangential_force_from_normal_changes_alone(contact, history):
    """Plastic loading and unloading with no tangential displacement leave Q = 0 inside
    as well as outside (branch T_NONE); a tangential loop started afterwards is the
    Algorithm 3.1 loop, starting at stiffness K_T0 of (3.7)/(3.8). (Before the fix, the
    step leaving the virgin curve put Q = +μP into the state through (2.11) with the
    (3.5) → (3.8) jump of K_T0, with no excursion line, and the later loop ran on the
    memoryless perpendicular spring of the 3-D rule.) The slip profile is exact there: the loop
    ends on the Mindlin–Deresiewicz value to round-off."""
    c = contact("elastoplastic", history=history)
    d_max = c.virgin_overlap(2600.0)
    pre = d_max * np.linspace(0.0, 1.0, 201)[1:]
    p_max = c.run(pre)[0][-1, 0]
    k_u, d_p, _ = c.unloading(p_max, d_max)
    d_hold = d_p + 0.6 * (d_max - d_p)
    p_hold = k_u * (d_hold - d_p) ** 1.5
    k0 = c.k_t0_unloading(p_hold, p_max)
    amp = 0.5 * 1.5 * c.mu * p_hold / k0
    n = 100
    tg = np.concatenate([np.zeros(pre.size + 5), np.linspace(0.0, amp, n + 1)[1:], np.linspace(amp, 0.0, n + 1)[1:]])
    ov = np.concatenate([pre, np.linspace(d_max, d_hold, 5), np.full(2 * n, d_hold)])
    f, i = c.run(ov, tg)
    k = pre.size + 5
    algorithm = history == ALGORITHM
    assert np.all(f[:k, 1] == 0.0) and np.all(i[:k, 1] == (tl.T_NONE if algorithm else tl.T_PROFILE))
    first = k0 * (tg[k] - tg[k - 1]) if algorithm else md_virgin(tg[k] - tg[k - 1], c.mu * p_hold, k0)
    assert f[k, 1] == pytest.approx(first, rel=1e-12)  # first step: K_T0 (the exact virgin step)
    assert set(i[k:, 1].tolist()) == ({tl.T_CONST_INC, tl.T_CONST_DEC} if algorithm else {tl.T_PROFILE})
    # hysteresis: back at δt = 0 the force is the MD value −0.055 μP (virgin to A, unload
    # by A), to the first-order error bound of test 5 (≤ φ/n per leg, two legs); exactly for the profile
    phi = c.mu * p_hold
    ref = md_unload(0.0, amp, md_virgin(amp, phi, k0), phi, k0)
    assert ref < -0.05 * phi and f[-1, 1] == pytest.approx(ref, abs=(2.0 / n if algorithm else 1e-12) * phi)


# ----------------------------------------------------------------------------- 10. branches
def _branch_designs(c, d0):
    """Designed single-contact histories, name → (overlap, tangential).

    The slip distance per step, μ|ΔP|/K_T0, sets what is "large" and "small" for the
    varying-P branches; it is measured from a normal-only run of the same overlap path
    (K_T0 from eq. 2.2, or (3.5)/(3.8) for the elasto-plastic contact)."""
    n = 50
    plastic = c.pc["py_hat"] > 0
    ramp = np.linspace(0.5 * d0, d0, n)
    fall = ramp[::-1]
    if plastic:  # the unloading curve is stiffer: fall to 30 % of the way to δ_p
        p_max = c.run(ramp)[0][-1, 0]
        d_p = c.unloading(p_max, d0)[1]
        fall = np.linspace(d0, d_p + 0.3 * (d0 - d_p), n)
    p = c.run(np.concatenate([ramp, fall]))[0][:, 0]
    dp_up, dp_down = np.median(np.abs(np.diff(p[:n]))), np.median(np.abs(np.diff(p[n:])))
    if plastic:
        a = c.a_ep(p[n - 1])
        k_up = 8.0 * a * c.g_eff * 3.0 * p[n - 1] * c.c_r(p[n - 1]) * c.r_star / (4.0 * a**3 * c.e_star)
        # on unloading K_T0 follows the contact radius of the unloading curve (∝ P^{1/3} for
        # the default thornton-radius law): take it half-way down the fall
        k_down = c.k_t0_unloading(p[n + n // 2], p[n - 1])
    else:
        k_up = k_down = c.k_t0(p[n - 1])
    slip_up, slip_down = c.mu * dp_up / k_up, c.mu * dp_down / k_down
    up_t = np.arange(n) * 3.0 * slip_up
    rise2 = ramp[-1] + (ramp - ramp[0])  # P keeps rising after the first ramp
    designs = {
        # 1, 2: constant P (overlap held), tangential up then down
        "const": (np.full(2 * n, ramp[0]), np.concatenate([np.arange(n), n - np.arange(n)]) * 0.01 * slip_up),
        # 3: P rising, Δδ ≥ μΔP/(K_T0)_{P_n} (simple loading, 2.8–2.9); 4: Δδ below it (2.10)
        "p_up_t_up_large": (ramp, up_t),
        "p_up_t_up_small": (ramp, np.arange(n) * 0.3 * slip_up),
        # 5: P rising, tangential reversing by more than the slip distance (2.14–2.15);
        # 6: by less (2.16)
        "p_up_t_down_large": (np.concatenate([ramp, rise2]),
                              np.concatenate([up_t, up_t[-1] - np.arange(1, n + 1) * 3.0 * slip_up])),
        "p_up_t_down_small": (np.concatenate([ramp, rise2]),
                              np.concatenate([up_t, up_t[-1] - np.arange(1, n + 1) * 0.3 * slip_up])),
        # 7: P falling, tangential still increasing (2.11–2.13)
        "p_down_t_up": (np.concatenate([ramp, fall]),
                        np.concatenate([np.arange(n) * 0.3 * slip_up,
                                        (n - 1) * 0.3 * slip_up + np.arange(1, n + 1) * slip_down])),
    }
    # 8–11: P falling and the tangential displacement reversing at f slip distances per
    # step (scanned: the boundaries sit near f ≈ 0.6 and 1.1 for both models). f = 3 unloads
    # below Q* + 2μΔP every step (8: 2.17–2.19); f = 1.2 alternates between that and
    # Q* + 2μΔP < Q < Q* + μΔP (9: 2.20–2.21); f = 0.05 stays above Q* + μΔP (line 97) with
    # |Δδ| within the bound of line 99 (10: 2.22–2.24); f = 0.8 also exceeds the bound on some
    # steps (11: 2.22 with 2.25).
    for f in (0.05, 0.8, 1.2, 3.0):
        designs[f"p_down_t_down_{f}"] = (np.concatenate([ramp, fall]),
                                         np.concatenate([up_t, up_t[-1] - np.arange(1, n + 1) * f * slip_down]))
    return designs


EXPECTED_BRANCHES = {
    "const": {tl.T_CONST_INC, tl.T_CONST_DEC},
    "p_up_t_up_large": {tl.T_PINC_INC},
    "p_up_t_up_small": {tl.T_PINC_INC_NS},
    "p_up_t_down_large": {tl.T_PINC_DEC},
    "p_up_t_down_small": {tl.T_PINC_DEC_NS},
    "p_down_t_up": {tl.T_PDEC_INC},
    "p_down_t_down_0.05": {tl.T_PDEC_DEC_3A},
    "p_down_t_down_0.8": {tl.T_PDEC_DEC_3A, tl.T_PDEC_DEC_3B},
    "p_down_t_down_1.2": {tl.T_PDEC_DEC_1, tl.T_PDEC_DEC_2},
    "p_down_t_down_3.0": {tl.T_PDEC_DEC_1},
}


@pytest.mark.parametrize("model", ["elastic", "elastoplastic"])
def test_every_algorithm_3_1_branch_is_reached(contact, model):
    c = contact(model, history=ALGORITHM)
    designs = _branch_designs(c, 1e-4)
    assert set(designs) == set(EXPECTED_BRANCHES)
    ov = join(*(d[0] for d in designs.values()))
    tg = join(*(d[1] for d in designs.values()))
    f, i = c.run(ov, tg)
    assert np.all(np.isfinite(f))
    reached_all, k = set(), 0
    for name, (o, _) in designs.items():
        codes = set((i[k : k + o.size, 1] & (tl.T_SLIDING - 1)).tolist())  # strip the sliding flag
        reached_all |= codes
        assert EXPECTED_BRANCHES[name] <= codes, (name, sorted(codes))
        k += o.size + 1
    assert set(range(tl.T_CONST_INC, tl.T_PDEC_DEC_3B + 1)) <= reached_all


# ----------------------------------------------------------------------------- 11. restitution
@pytest.fixture(scope="module")
def restitution_curve(contact):
    """Quasi-static restitution of a sphere (R = 0.1 m, aluminium-paper) on a rigid wall:
    W_in = ∫ virgin P dδ to δ_max, W_out = ∫ unloading P dδ from δ_max down to δ_p,
    ½ m v² = W_in, e = √(W_out / W_in), from the law's own outputs on fine grids."""
    r = R_I
    m = MAT.density * 4.0 / 3.0 * math.pi * r**3
    c = contact("elastoplastic", wall=True, m_star=m)
    d_y = c.hertz_overlap(c.p_y)
    factors = np.concatenate([[0.3, 0.6, 0.9, 0.999], np.geomspace(1.05, 60.0, 30)])
    n_up, n_down = 3000, 2000  # different grids: the ratio is not exact by construction
    segs = []
    for fac in factors:
        d_max = fac * d_y
        segs += [d_max * np.linspace(0.0, 1.0, n_up + 1), d_max * np.linspace(1.0, 0.0, n_down + 1)[1:], [-1.0]]
    ov = np.concatenate(segs)
    f, i = c.run(ov)
    p = f[:, 0]
    k, rows = 0, []
    for fac in factors:
        up, down = slice(k, k + n_up + 1), slice(k + n_up, k + n_up + n_down + 1)
        w_in = trapezoid(ov[up], p[up])
        w_out = -trapezoid(ov[down], p[down])
        err = trapezoid_error_bound(ov[up], p[up]) + trapezoid_error_bound(ov[down], p[down])
        rows.append((math.sqrt(2.0 * w_in / m), math.sqrt(w_out / w_in), err / w_in, p[k + n_up]))
        k += n_up + n_down + 2
    v, e, rel_err, p_max = (np.array(col) for col in zip(*rows))
    return c, m, v, e, rel_err, p_max


def test_restitution_elastic_below_yield_and_decreasing_above(restitution_curve):
    c, m, v, e, rel_err, p_max = restitution_curve
    below = p_max <= c.p_y
    assert below.sum() == 4 and (~below).sum() == 30
    # e = 1 below yield: the same Hertz curve both ways; only the quadrature differs
    # (bound rel_err ≈ 1e-7; the requested 1e-3 is far looser, 1e-5 still safe)
    assert np.all(np.abs(e[below] - 1.0) <= 1e-5)
    assert np.all(rel_err <= 1e-5)
    # above yield e < 1 and decreases monotonically with v: successive values differ by
    # ≥ 1e-3 here, far above the quadrature error
    assert np.all(e[~below] < 1.0 - 1e-4)
    assert np.all(np.diff(v) > 0) and np.all(np.diff(e[~below]) < -10 * rel_err[~below][1:])


def test_restitution_within_published_band(restitution_curve):
    from epdem import restitution_refs as rr

    c, m, v, e, rel_err, p_max = restitution_curve
    v_y = rr.yield_velocity(c.e_star, c.r_star, m, c.p_y)
    # v_Y of the references (Hertz work to P_Y) against ours (trapezoid of the law to δ_Y):
    # between the 0.999 δ_Y and 1.05 δ_Y grid points
    assert v[3] < v_y < v[4]
    ratio = v / v_y
    # Band range 1–50 v_Y, starting at 1.2 v_Y: just above yield the VQZ law dissipates a
    # little more than the lower edge (Thornton's pressure-capped model), e.g. e = 0.9976
    # against 0.9992 at 1.06 v_Y. That is the law itself, not a numerical effect: a^p and
    # C_R grow linearly in ⟨P − P_Y⟩ (eqs. 1.8, 1.12), so δ_p and 1 − e² start linearly in
    # v − v_Y, while Thornton's dissipation starts at about second order; the curves
    # cross near 1.2 v_Y (e = 0.991 vs 0.989 at 1.26 v_Y).
    sel = (ratio >= 1.2) & (ratio <= 50.0)
    assert sel.sum() >= 20
    lower, upper = rr.restitution_band(ratio[sel])
    # the band edges are model curves, not data: no extra tolerance beyond quadrature
    assert np.all(e[sel] >= lower - 1e-6), list(zip(ratio[sel], e[sel], lower))
    assert np.all(e[sel] <= upper + 1e-6), list(zip(ratio[sel], e[sel], upper))
    near = (ratio > 1.0) & (ratio < 1.2)
    assert near.sum() >= 1 and np.all(e[near] > 0.99)


# ----------------------------------------------------------------------------- force-driven
def test_force_driven_inverts_displacement_driven(contact):
    c = contact("elastic")
    n = 600
    ov = 1e-4 * np.linspace(0.0, 1.0, n + 1)[1:] ** 1.3  # P strictly rising
    x = np.linspace(0.0, 1.0, n)
    tg = 4e-6 * np.sin(3.0 * math.pi * x) * x  # reversals, |Q| well below μP
    f, i = c.run(ov, tg)
    assert np.all(np.diff(f[:, 0]) > 0)
    assert np.all(np.abs(f[:, 1]) < 0.9 * c.mu * f[:, 0])
    g, gi = c.run_force(f[:, 0], f[:, 1])
    # bisection to 1e-15 relative on each increment; 1e-9 relative is a wide margin over its
    # accumulation over the 600 increments
    np.testing.assert_allclose(g[:, 5], ov, rtol=1e-9, atol=0)
    # the first step has K_T0(P_0 = 0) = 0, so its Δδ is undetermined (Q = 0 for any Δδ):
    # compare displacements relative to step 0
    np.testing.assert_allclose(g[:, 6] - g[0, 6], tg - tg[0], rtol=0, atol=1e-9 * np.abs(tg).max())
    np.testing.assert_allclose(g[:, 1], f[:, 1], rtol=0, atol=1e-9 * np.abs(f[:, 1]).max())
    np.testing.assert_allclose(g[:, 0], f[:, 0], rtol=1e-9)

