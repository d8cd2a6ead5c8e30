"""Planar kinematics shared by every phase.

Angles are measured from the upward slope normal, positive clockwise; a leg at angle theta
points from toe to hip along ``u(theta) = (sin theta, cos theta)``; ``u_perp(theta) =
du/dtheta = (cos theta, -sin theta)``. Single-support state (shape ``(6,)``):
``y = [theta_s, dtheta_s, r, dr, theta_n, dtheta_n]`` with stance length ``L = l + r``.
"""

import jax.numpy as jnp

from .sincos import sin_cos


def u(theta):
    """Unit vector along a leg at angle theta, toe -> hip. Shape ``(..., 2)``."""
    sin, cos = sin_cos(theta)
    return jnp.stack([sin, cos], axis=-1)


def u_perp(theta):
    """``du/dtheta = (cos theta, -sin theta)``: the direction of increasing theta."""
    sin, cos = sin_cos(theta)
    return jnp.stack([cos, -sin], axis=-1)


def hip_velocity(y, l):
    """Hip velocity in single support: ``v = dr u(theta_s) + L dtheta_s u'(theta_s)``."""
    theta_s, dtheta_s, r, dr = y[0], y[1], y[2], y[3]
    return dr * u(theta_s) + (l + r) * dtheta_s * u_perp(theta_s)


def swing_foot_height(y, l):
    """Height of the swing foot above the ground, ``L cos theta_s - l cos theta_n`` [m]."""
    _, (cos_s, cos_n) = sin_cos(jnp.stack([y[0], y[4]]))
    return (l + y[2]) * cos_s - l * cos_n


def step_length(y, l):
    """Toe-to-toe distance at heel strike, ``d = L sin theta_s - l sin theta_n`` [m]."""
    (sin_s, sin_n), _ = sin_cos(jnp.stack([y[0], y[4]]))
    return (l + y[2]) * sin_s - l * sin_n
