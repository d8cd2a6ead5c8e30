"""Single support, with the ankle spring latched (SS) or extending (SSP).

State ``y = [theta_s, theta_s', r, r', theta_n, theta_n']``, stance length ``L = l + r``. In
the epsilon-leg limit only the hip mass carries inertia (docs/model.md, "Single support (SS)" and "Single-support pushoff (SSP)").

SSP: the released spring pushes with ``F = k (r0 - r)``, which is also the stance load N:

    r''       = F / m_b + L theta_s'^2 - g cos(theta_s + gamma)
    theta_s'' = (g sin(theta_s + gamma) - 2 r' theta_s') / L

SS: the spring is latched at ``r = r' = 0``, so ``r'' = 0`` and the same equation gives
``theta_s'' = (g/l) sin(theta_s + gamma)``; the load is the rigid leg's constraint force
``N = m_b (g cos(theta_s + gamma) - l theta_s'^2)``.

Both: the swing leg is a pendulum of length b hanging from the hip, which the stance leg
pushes with N along u(theta_s):  ``theta_n'' = N / (m_b b) sin(theta_s - theta_n)``.
"""

import jax.numpy as jnp

from .sincos import cos, sin_cos
from .spring import spring_force


def _rigid_load(cos_stance, dtheta_s, p):
    """``m_b (g cos(theta_s + gamma) - l theta_s'^2)`` [N] from ``cos(theta_s + gamma)``."""
    return p.m_b * (p.g * cos_stance - p.l * dtheta_s**2)


def rigid_stance_load(y, p):
    """Axial load of the latched (rigid) stance leg on the hip [N]."""
    return _rigid_load(cos(y[0] + p.slope), y[1], p)


def _stance_load(cos_stance, y, p, extending):
    """``stance_load`` from ``cos(theta_s + gamma)``, which the field computes with its other angle."""
    return jnp.where(extending, spring_force(y[2], p), _rigid_load(cos_stance, y[1], p))


def stance_load(y, p, extending):
    """Axial load N of the stance leg on the hip [N] (compression > 0)."""
    return _stance_load(cos(y[0] + p.slope), y, p, extending)


def single_support_field(t, y, args):
    """``dy/dt`` in single support; ``args = (params, extending, ...)``: SSP if extending."""
    del t
    p, extending = args[0], args[1]
    theta_s, dtheta_s, r, dr, theta_n, dtheta_n = y
    # Both angles in one reduction: half the operations for XLA to compile (sincos.py).
    (sin_stance, sin_between), (cos_stance, _) = sin_cos(jnp.stack([theta_s + p.slope, theta_s - theta_n]))
    load = _stance_load(cos_stance, y, p, extending)
    length = p.l + r
    ddr = jnp.where(extending, load / p.m_b + length * dtheta_s**2 - p.g * cos_stance, 0.0)
    ddtheta_s = (p.g * sin_stance - 2.0 * dr * dtheta_s) / length
    ddtheta_n = load / (p.m_b * p.b) * sin_between
    return jnp.stack([dtheta_s, ddtheta_s, dr, ddr, dtheta_n, ddtheta_n])
