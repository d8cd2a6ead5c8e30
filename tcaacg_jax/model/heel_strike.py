"""The heel-strike (collision) map, with the impulsive pushoff that may precede it.

docs/model.md, "Heel strike: the collision map": the hip velocity before impact is ``v- = dr u(theta_s) + L theta_s'
u'(theta_s)``; the front leg (the old swing leg) has direction ``u_f = u(theta_n-)``. The
impact is perfectly inelastic and the massless rigid front leg takes the whole impulse:

    v+ = v- - (v- . u_f) u_f,        impact loss = 1/2 m_b (v- . u_f)^2,

which needs ``v- . u_f < 0`` (else ``stall``). The rear spring takes no impulse: ``r+ = r-``,
``r'+ = v+ . u(theta_s-)``. A spring not yet extending is released now (post-collision
pushoff); from ``r- = r'- = 0`` this gives the paper's eq. (3),
``r'+ = (l/2) theta_s'- sin(2 alpha)``, ``alpha = theta_s- - theta_n-``; ``r'+ < 0`` would
drive the leg into its stop: ``stall``.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .geometry import hip_velocity, step_length, u, u_perp


class Collision(NamedTuple):
    """What the collision map gives: the double-support start and the impact's accounts."""

    z: jax.Array  # [phi, phi'] of double support: front-leg angle and rate
    d: jax.Array  # step length [m]
    dr: jax.Array  # rear-spring rate just after impact [m/s]
    loss: jax.Array  # kinetic energy lost in the impact [J]
    stall: jax.Array  # bool: the impact cannot happen as modelled


def post_collision_spring_rate(l, dtheta_s, alpha):
    """The paper's eq. (3): ``r'+ = (l/2) theta_s'- sin(2 alpha)`` for a rigid rear leg."""
    return 0.5 * l * dtheta_s * jnp.sin(2.0 * alpha)


def impulsive_pushoff(v, theta_s, p):
    """Kuo (2002) pushoff: an impulse P along the trailing leg just before heel strike,
    ``v' = v + (P/m_b) u(theta_s)``, sized so that ``1/2 m_b (|v'|^2 - |v|^2) = E``:
    ``P/m_b = -(v.u) + sqrt((v.u)^2 + 2 E / m_b)``."""
    along = v @ u(theta_s)
    return v + (-along + jnp.sqrt(along**2 + 2.0 * p.energy / p.m_b)) * u(theta_s)


def heel_strike(y, p, extending):
    """Collision map from the single-support state ``y`` just before heel strike.

    ``extending`` says whether the spring was already extending (SSP) at the strike; if not,
    a spring-mode walker with r0 > 0 releases it now."""
    theta_s, theta_n = y[0], y[4]
    v = hip_velocity(y, p.l)
    if p.mode == "impulsive":
        v = impulsive_pushoff(v, theta_s, p)
    u_f = u(theta_n)
    v_f = v @ u_f
    v_plus = v - v_f * u_f
    dr_plus = v_plus @ u(theta_s)
    released_now = (p.r0_eff > 0) & jnp.logical_not(extending)
    stall = (v_f >= 0) | (released_now & (dr_plus < 0))
    z = jnp.stack([theta_n, v_plus @ u_perp(theta_n) / p.l])
    return Collision(z=z, d=step_length(y, p.l), dr=dr_plus, loss=0.5 * p.m_b * v_f**2, stall=stall)
