"""Liftoff: where double support ends and the Poincare section lies (docs/model.md, "Liftoff and the Poincaré section").

The Poincare state is ``q = [theta_s', theta_n, theta_n']`` at liftoff. The new stance leg is
the front leg (``theta_s = phi``), the new swing leg the lifting rear leg, whose angle and rate
are those of ``w = hip - rear toe`` with the rear toe fixed. theta_s is not part of q: it
follows from ``l cos theta_s = (l + r0) cos theta_n`` with theta_s < 0, so a state is on the
section only for ``theta_n >= arccos(l / (l + r0))``.
"""

import jax.numpy as jnp

from .double_support import rear_leg
from .geometry import u_perp
from .params import namespace
from .sincos import cos


def liftoff_state(z, d, p):
    """Poincare state ``q = [phi', theta_n, theta_n']`` at the end of double support."""
    phi, dphi = z[0], z[1]
    w, _, _, _ = rear_leg(z, d, p)
    dw = p.l * dphi * u_perp(phi)
    theta_n = jnp.arctan2(w[0], w[1])
    dtheta_n = (dw[0] * w[1] - w[0] * dw[1]) / (w[0] ** 2 + w[1] ** 2)
    return jnp.stack([dphi, theta_n, dtheta_n])


def min_swing_angle(p):
    """Smallest theta_n on the Poincare section, ``arccos(l / (l + r0))`` [rad]."""
    return namespace(p.l).arccos(p.l / (p.l + p.r0_eff))


def stance_start(q, p):
    """Single-support start ``y0 = [theta_s, theta_s', 0, 0, theta_n, theta_n']`` from ``q``,
    and whether ``q`` lies on the section. Off the section, ``y0`` is a finite placeholder."""
    cos_s = (p.l + p.r0_eff) * cos(q[1]) / p.l
    valid = jnp.all(jnp.isfinite(q)) & (q[1] >= min_swing_angle(p)) & (q[1] < jnp.pi / 2)
    safe_cos = jnp.where(valid, jnp.clip(cos_s, -1.0, 1.0), 0.5)  # double-where: finite grads
    theta_s = -jnp.arccos(safe_cos)
    q_safe = jnp.where(valid, q, jnp.array([1.0, 0.3, -1.0]))
    zero = jnp.zeros_like(theta_s)
    y0 = jnp.stack([theta_s, q_safe[0], zero, zero, q_safe[1], q_safe[2]])
    return y0, valid
