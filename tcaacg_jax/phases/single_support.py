"""Single support (SS): rigid stance leg of length l, spring latched (r = dr = 0).

In the epsilon-leg limit only the hip mass carries inertia (MODEL.md, "Phases" 1):

    theta_s'' = (g / l) sin(theta_s + gamma)
    N         = m_b (g cos(theta_s + gamma) - l theta_s'^2)      (axial load, compression > 0)
    theta_n'' = N / (m_b b) sin(theta_s - theta_n)                (swing leg, a pendulum of
                                                                   length b on the hip)
"""

import jax.numpy as jnp


def swing_leg_acceleration(theta_s, theta_n, load, p):
    """``theta_n'' = N / (m_b b) sin(theta_s - theta_n)``: the swing leg hangs from the hip,
    which the stance leg pushes with force N along u(theta_s)."""
    return load / (p.m_b * p.b) * jnp.sin(theta_s - theta_n)


def rigid_stance_load(y, p):
    """Axial load of the rigid stance leg on the hip, ``m_b (g cos(theta_s+gamma) - l w^2)`` [N]."""
    return p.m_b * (p.g * jnp.cos(y[0] + p.slope) - p.l * y[1] ** 2)


def single_support_field(t, y, p):
    """``dy/dt`` of single support for ``y = [theta_s, w_s, r, dr, theta_n, w_n]`` (r, dr frozen)."""
    del t
    theta_s, dtheta_s, _, _, theta_n, dtheta_n = y
    ddtheta_s = p.g / p.l * jnp.sin(theta_s + p.slope)
    ddtheta_n = swing_leg_acceleration(theta_s, theta_n, rigid_stance_load(y, p), p)
    zero = jnp.zeros_like(theta_s)
    return jnp.stack([dtheta_s, ddtheta_s, zero, zero, dtheta_n, ddtheta_n])
