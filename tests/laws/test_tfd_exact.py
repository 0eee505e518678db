"""The VQZ TFD (`elastic`, and `elastoplastic` below P_Y) against exact Hertz + Cattaneo–Mindlin–
Deresiewicz theory: the MDR spring bed of tests/mdr_reference.py, independent of kernels/.

* driven impact histories: δ_n(t), δ_t(t) of exact elastic oblique impacts (aluminium sphere,
  R = 5 mm, rigid flat, v_n = 0.5 m/s, Ψ1 from 0.05 to 6) fed to the single-contact driver;
* seeded random histories: P and δ_t bounded random walks (:func:`random_walk_history`);
* invariants of exact theory, in both excursion signs.
"""
import math

import numpy as np
import pytest

import mdr_reference as ref
from epdem import materials as M
from tangential_support import (ALU, BED, E_STAR, MU, PSI1, R, held_walk_history, impact, invariant_excess,
                                k_stick, random_walk_history)


@pytest.fixture(scope="module")
def drive(single_contact_driver):
    """drive(model, δ_n, δ_t) -> (P, Q) from the single-contact driver, a rigid flat (R* = R)."""
    def run(model, dn, dt):
        sc = single_contact_driver(model)
        sc.set_pair(M.pair_constants(model, ALU, None), R, 1.0)
        dn = np.ascontiguousarray(dn, np.float64)
        out_f = np.zeros((dn.size, 7))
        out_i = np.zeros((dn.size, 2), np.int32)
        sc.displacement_driven(dn, np.ascontiguousarray(dt, np.float64), out_f, out_i)
        return out_f[:, 0], out_f[:, 1]
    return run


@pytest.mark.parametrize("model", ["elastic", "elastoplastic"])
def test_driven_impact_histories_follow_the_exact_bed(drive, model):
    worst = []
    for psi1 in PSI1:
        h = impact(psi1)
        p, q = drive(model, h["delta_n"], h["delta_t"])
        np.testing.assert_allclose(p, h["p"], rtol=2e-3, atol=1e-3 * h["p"].max())
        worst.append(float(np.abs(q - h["q"]).max() / np.abs(h["q"]).max()))
    print(f"\n{model}: max|Q − Q_exact|/max|Q_exact| per Ψ1 {dict(zip(PSI1, np.round(worst, 4)))}")
    assert max(worst) <= 0.02


def test_elastoplastic_below_yield_equals_elastic(drive):
    h = impact(1.0)
    _p, q_el = drive("elastic", h["delta_n"], h["delta_t"])
    _p, q_ep = drive("elastoplastic", h["delta_n"], h["delta_t"])
    np.testing.assert_allclose(q_ep, q_el, rtol=1e-12, atol=1e-12 * np.abs(q_el).max())


def test_random_histories_follow_the_exact_bed(drive):
    rms = []
    for seed in (1, 2, 3, 4):
        dn, dt = random_walk_history(seed)
        _p, q_ex = ref.driven(BED, dn, dt)
        _p, q = drive("elastic", dn, dt)
        rms.append(float(np.sqrt(np.mean((q - q_ex) ** 2)) / np.abs(q_ex).max()))
    print(f"\nrandom walks: rms(Q − Q_exact)/max|Q_exact| {np.round(rms, 4)}")
    assert max(rms) <= 0.05


def test_the_exact_bed_satisfies_the_invariants():
    """The checker itself, on the reference (its bound is met to the bed's round-off)."""
    dn, dt = held_walk_history(5)
    p, q = ref.driven(BED, dn, dt)
    excess = invariant_excess(dn, dt, p, q)
    assert max(excess[:3]) <= 1e-9 and excess[3] > 1e-3


def test_invariants_of_exact_theory(drive):
    """invariant_excess in both excursion signs: each history is also run mirrored (δ_t → −δ_t)."""
    worst = np.zeros(4)
    for seed in (5, 6, 7):
        dn, dt = held_walk_history(seed)
        for sign in (1.0, -1.0):
            p, q = drive("elastic", dn, sign * dt)
            worst = np.maximum(worst, invariant_excess(dn, sign * dt, p, q))
    print(f"\ninvariant excess / μP_max: step bound {worst[0]:.2e}, rising P {worst[1]:.2e}, "
          f"falling P {worst[2]:.2e}, with the last slip {worst[3]:.2e}")
    assert worst[:3].max() <= 1e-9


def masing_history(cycles=20, leg=50, p_swing=0.005, period_legs=14.6):
    """Load to Q = 0.5 μP, then unload and reload by 0.05 μP/K_T0 cycle after cycle, 50 steps a
    leg, while P swings smoothly by ±p_swing (a sine over period_legs legs) around P at 1 µm.
    Returns (δ_n, δ_t, μP_0, the step indices of the upper turning points)."""
    d0 = 1e-6
    p0 = 4.0 / 3.0 * E_STAR * math.sqrt(R) * d0**1.5
    phi, k0 = MU * p0, float(k_stick(d0))
    d1 = 1.5 * phi / k0 * (1.0 - 0.5 ** (2.0 / 3.0))  # the virgin displacement to Q = 0.5 μP
    amp = 0.05 * phi / k0
    up = np.linspace(0.0, d1, 200)
    one = np.concatenate([np.linspace(d1, d1 - amp, leg + 1)[1:], np.linspace(d1 - amp, d1, leg + 1)[1:]])
    dt = np.concatenate([up, np.tile(one, cycles)])
    n = dt.size - up.size
    swing = np.concatenate([np.zeros(up.size), p_swing * np.sin(2.0 * np.pi * np.arange(n) / (leg * period_legs))])
    tops = up.size - 1 + 2 * leg * np.arange(1, cycles + 1)
    return d0 * (1.0 + swing) ** (2.0 / 3.0), dt, phi, tops


def test_partial_loops_close_while_p_varies(drive):
    """Masing's rules with P varying by 1 % (±0.5 %): the upper turning point of 20 partial cycles
    stays within 1 % μP of 0.5 μP, as in the exact bed (the DEM compiles the same memory in)."""
    dn, dt, phi, tops = masing_history()
    _p, q = drive("elastic", dn, dt)
    _p, q_ex = ref.driven(BED, dn, dt)
    drift, drift_ex = np.abs(q[tops] / phi - 0.5).max(), np.abs(q_ex[tops] / phi - 0.5).max()
    print(f"\nupper turning points over 20 cycles: law {q[tops[0]] / phi:.4f} … {q[tops[-1]] / phi:.4f} μP "
          f"(drift {drift:.2e}), exact bed drift {drift_ex:.2e}")
    assert drift_ex < 0.01 and drift < 0.01
