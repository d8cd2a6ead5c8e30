"""The ankle spring and the forces that decide when it pushes (docs/model.md, "The pushoff event").

The spring is enabled once ``-theta_s < trig``; pushoff starts when, enabled, the propulsive
force beats the impeding one, ``F_p > F_i`` (then ``r'' > 0`` at ``r = 0``).
"""

from .sincos import cos


def spring_force(r, p):
    """Force of the ankle spring at extension r, ``F = k (r0 - r)`` [N] (push > 0)."""
    return p.k * (p.r0 - r)


def propulsive_force(y, p):
    """``F_p = k (r0 - r) + m_b L theta_s'^2`` [N]: spring plus centrifugal push along the leg
    (the paper's ``k r0 + m_b l theta_s'^2`` at r = 0)."""
    return spring_force(y[2], p) + p.m_b * (p.l + y[2]) * y[1] ** 2


def impeding_force(y, p):
    """``F_i = m_b g cos(theta_s + gamma)`` [N]: the radial part of gravity."""
    return p.m_b * p.g * cos(y[0] + p.slope)
