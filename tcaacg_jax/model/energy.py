"""Mechanical energies that each continuous phase conserves (docs/model.md, "Per-step quantities and energy bookkeeping").

Potential energy is measured from the stance (or front) toe; with a slope gamma the height
along gravity of a point at ``L u(theta)`` is ``L cos(theta + gamma)``. The spring term
``1/2 k (r0 - r)^2`` is included throughout (constant while the spring is latched at r = 0).
"""

from .double_support import rear_leg
from .geometry import hip_velocity
from .sincos import cos


def hip_energy(theta, dtheta, length, p):
    """Kinetic + gravitational energy of the hip on a rigid leg: ``1/2 m_b L^2 w^2 + m_b g L cos(theta + gamma)``."""
    return 0.5 * p.m_b * (length * dtheta) ** 2 + p.m_b * p.g * length * cos(theta + p.slope)


def single_support_energy(y, p):
    """Energy of SS and SSP: hip kinetic + gravitational + spring [J]."""
    v = hip_velocity(y, p.l)
    length = p.l + y[2]
    return 0.5 * p.m_b * (v @ v) + p.m_b * p.g * length * cos(y[0] + p.slope) + 0.5 * p.k * (p.r0_eff - y[2]) ** 2


def double_support_energy(z, d, p):
    """Energy of DS: hip kinetic + gravitational (front toe at the origin) + rear spring [J]."""
    _, r, _, _ = rear_leg(z, d, p)
    return hip_energy(z[0], z[1], p.l, p) + 0.5 * p.k * (p.r0_eff - r) ** 2
