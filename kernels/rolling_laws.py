"""Rolling resistance: a torque that opposes the relative rolling of two bodies in contact.

Two laws from Ai, Chen, Rotter & Ooi (2011), "Assessment of rolling resistance models in
discrete element simulations", Powder Technology 206, 269–282:

* ``constant`` — model A, a constant directional torque (their eq. 5):
  M_r = −μ_r R* P ω̂_r, ω_r the relative angular velocity in the tangent plane.
  Simple and rate-independent, but it never lets a contact come to rest in rolling:
  the torque flips with ω_r from step to step (their Fig. 5).
* ``spring`` — model C, an elastic–perfectly-plastic spring on the relative rolling rotation θ_r
  (their eqs. 13–16): ΔM_r = −k_r Δθ_r, |M_r| ≤ μ_r R* P, with the rolling stiffness
  k_r = 2.25 k_n μ_r² R*² (their eq. 14, after Iwashita & Oda 1998), k_n the normal contact
  stiffness (the tangent Hertz stiffness 2E*a for the Hertz-type laws), plus their viscous torque
  M_d = −η_r 2√(I_r k_r) ω_r while the spring is below its limit (eqs. 17–19, η_r = 0.3 as they
  recommend; I_r the moment of inertia of the rolling mode about the contact point, eq. 20); the
  total is held to the limit as well.
  Without M_d the spring keeps ringing and, unloading in every swing, transmits less than the
  limit torque to a rolling body. It holds a rolling contact at rest under a torque below the
  limit, as static friction does.

The torque acts on body i (and −M_r on j); twisting (the component of ω_r along n) is not resisted.
"""
import taichi as ti

ROLLING_LAWS = ("constant", "spring")
ROLLING_STIFFNESS_FACTOR = 2.25  # k_r = 2.25 k_n μ_r² R*² (Ai et al. 2011, eq. 14)
ROLLING_DAMPING_RATIO = 0.3      # η_r of the viscous torque (Ai et al. 2011, §2.3)


@ti.func
def rolling_stiffness(k_n, mu_r, r_star):
    """k_r = 2.25 k_n μ_r² R*² (Ai et al. 2011, eq. 14)."""
    return ROLLING_STIFFNESS_FACTOR * k_n * mu_r * mu_r * r_star * r_star


@ti.func
def spring_torque(m_old, dtheta, k_r, m_max):
    """Model C, eqs. 13–16: the trial torque M − k_r Δθ_r, scaled back onto the limit
    |M| ≤ M_max = μ_r R* P when it exceeds it (elastic–perfectly plastic). Returns the torque
    and 1 when the limit is reached (the contact rolls), else 0."""
    trial = m_old - k_r * dtheta
    mag = trial.norm()
    out = trial
    rolling = 0
    if mag >= m_max:
        rolling = 1
        if mag > 0.0:
            out = trial * (m_max / mag)
    return out, rolling


@ti.func
def damped_spring_torque(m_spring, w_roll, k_r, i_roll, m_max):
    """Model C, eqs. 17–19: the spring torque plus M_d = −η_r 2√(I_r k_r) ω_r while the spring
    is below its limit. Ours: the sum is held to |M| ≤ M_max too (a fast spin would otherwise get a
    viscous torque many times the limit in the steps before the spring reaches it)."""
    out = m_spring - ROLLING_DAMPING_RATIO * 2.0 * ti.sqrt(i_roll * k_r) * w_roll
    mag = out.norm()
    if mag > m_max:
        out *= m_max / mag
    return out


@ti.func
def constant_torque(w_roll, m_max):
    """Model A, eq. 5: M = −M_max ω̂_r (zero when there is no relative rolling)."""
    out = 0.0 * w_roll
    mag = w_roll.norm()
    if mag > 0.0:
        out = w_roll * (-m_max / mag)
    return out
