"""Single support pushoff (SSP): the released ankle spring extends the stance leg.

State ``y = [theta_s, w_s, r, dr, theta_n, w_n]``, stance length ``L = l + r``, spring force
``F = k (r0 - r)`` which is also the stance load N (MODEL.md, "Phases" 3):

    r''       = F / m_b + L theta_s'^2 - g cos(theta_s + gamma)
    theta_s'' = (g sin(theta_s + gamma) - 2 r' theta_s') / L
    theta_n'' = F / (m_b b) sin(theta_s - theta_n)
"""

import jax.numpy as jnp

from .single_support import swing_leg_acceleration


def spring_force(r, p):
    """Force of the ankle spring at extension r, ``F = k (r0 - r)`` [N] (push > 0)."""
    return p.k * (p.r0 - r)


def propulsive_force(y, p):
    """``F_p = k (r0 - r) + m_b L theta_s'^2`` [N]: spring plus centrifugal push along the leg
    (the paper's ``k r0 + m_b l theta_s'^2`` at r = 0)."""
    return spring_force(y[2], p) + p.m_b * (p.l + y[2]) * y[1] ** 2


def impeding_force(y, p):
    """``F_i = m_b g cos(theta_s + gamma)`` [N]: the radial part of gravity."""
    return p.m_b * p.g * jnp.cos(y[0] + p.slope)


def single_support_pushoff_field(t, y, p):
    """``dy/dt`` of single support pushoff."""
    del t
    theta_s, dtheta_s, r, dr, theta_n, dtheta_n = y
    force = spring_force(r, p)
    length = p.l + r
    ddr = force / p.m_b + length * dtheta_s**2 - p.g * jnp.cos(theta_s + p.slope)
    ddtheta_s = (p.g * jnp.sin(theta_s + p.slope) - 2.0 * dr * dtheta_s) / length
    ddtheta_n = swing_leg_acceleration(theta_s, theta_n, force, p)
    return jnp.stack([dtheta_s, ddtheta_s, dr, ddr, dtheta_n, ddtheta_n])
