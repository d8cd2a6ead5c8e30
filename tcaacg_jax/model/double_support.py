"""Double support (DS): one degree of freedom, both toes on the ground.

The front toe is at the origin, the rear toe at ``(-d, 0)``, d the step length. The state is
``z = [phi, w]``, phi the front-leg angle; hip ``h = l u(phi)``; rear leg ``w = h + (d, 0)``,
extension ``r = |w| - l``, direction ``u_r = w / |w|``, spring force ``F = k (r0 - r)``
(docs/model.md, "Double support (DS)"):

    l phi'' = g sin(phi + gamma) + (F / m_b) (u_r . u'(phi))
    N_f     = m_b (g cos(phi + gamma) - l phi'^2) - F (u_r . u(phi))     (front-leg load)
"""

import jax.numpy as jnp

from .geometry import u, u_perp
from .sincos import cos, sin
from .spring import spring_force


def rear_leg(z, d, p):
    """Rear leg of double support: ``(w, r, dr, u_r)``, with ``dr = dh/dt . u_r``."""
    phi, dphi = z[0], z[1]
    w = p.l * u(phi) + jnp.stack([d, jnp.zeros_like(d)])
    length = jnp.sqrt(w[0] ** 2 + w[1] ** 2)
    u_r = w / length
    hip_velocity = p.l * dphi * u_perp(phi)
    return w, length - p.l, hip_velocity @ u_r, u_r


def front_leg_load(z, d, p):
    """Axial load N_f of the rigid front leg on the hip [N]; must stay >= 0."""
    phi, dphi = z[0], z[1]
    _, r, _, u_r = rear_leg(z, d, p)
    return p.m_b * (p.g * cos(phi + p.slope) - p.l * dphi**2) - spring_force(r, p) * (u_r @ u(phi))


def double_support_field(t, z, args):
    """``dz/dt`` of double support; ``args = (params, d)``."""
    del t
    p, d = args
    phi, dphi = z[0], z[1]
    _, r, _, u_r = rear_leg(z, d, p)
    ddphi = (p.g * sin(phi + p.slope) + spring_force(r, p) / p.m_b * (u_r @ u_perp(phi))) / p.l
    return jnp.stack([dphi, ddphi])
