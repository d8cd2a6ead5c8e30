"""The heel-strike (collision) map, with the impulsive pushoff that may precede it.

docs/model.md, "Heel strike: the collision map": the hip velocity before impact is ``v- = dr u(theta_s) + L theta_s'
u'(theta_s)``; the front leg (the old swing leg) has direction ``u_f = u(theta_n-)``. The
impact is perfectly inelastic and the massless rigid front leg takes the whole impulse:

    v+ = v- - (v- . u_f) u_f,        impact loss = 1/2 m_b (v- . u_f)^2,

which needs ``v- . u_f < 0`` (else ``stall``); a ``v- . u_f`` within ``GRAZING`` |v-| of zero
counts as not approaching (a strike with the legs together, where rounding alone sets the sign:
docs/model.md, "Heel strike: the collision map"). The rear spring takes no impulse: ``r+ = r-``,
``r'+ = v+ . u(theta_s-)``. A spring not yet extending is released now (post-collision
pushoff); from ``r- = r'- = 0`` this gives the paper's eq. (3),
``r'+ = (l/2) theta_s'- sin(2 alpha)``, ``alpha = theta_s- - theta_n-``; ``r'+ < 0`` would
drive the leg into its stop: ``stall``.

In impulsive mode an impulse ``P u_s`` along the trailing leg (``u_s = u(theta_s-)``) adds the
energy E, at the time ``Params.pushoff_timing`` says (docs/model.md, "Impulsive pushoff timing";
``c = u_s . u_f = cos(theta_s- - theta_n-)``, the cosine of the angle between the legs):

- ``pre``: just before the collision (``impulsive_pushoff``), then the collision above;
- ``post``, ``post_pinned``: the collision first, then the push while the front foot is down,
  the front leg's impulse ``Q u_f`` keeping the hip on its circle, ``Q = -P c``: a pull for
  legs less than 90 deg apart. ``post`` keeps the model's unilateral contacts, so a pull is ``flight``;
  ``post_pinned`` holds the front foot down (Kuo 2002's idealisation) and allows it;
- ``simultaneous``: both impulses at once, ``Q = -m_b (v- . u_f) - P c``, which must push
  (``Q >= 0``, else ``flight``); the impact loss is the front leg's negative work.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .geometry import hip_velocity, step_length, u, u_perp
from .sincos import sin

# |v- . u_f| / |v-| below which the hip is not approaching the front toe: with the legs together
# v- is perpendicular to u_f, and the event location leaves them ~1e-12 rad apart.
GRAZING = 1e-9


class Collision(NamedTuple):
    """What the collision map gives: the double-support start and the impact's accounts."""

    z: jax.Array  # [phi, phi'] of double support: front-leg angle and rate
    d: jax.Array  # step length [m]
    dr: jax.Array  # rear-spring rate just after impact [m/s]
    loss: jax.Array  # kinetic energy lost in the impact [J]
    stall: jax.Array  # bool: the impact cannot happen as modelled
    flight: jax.Array  # bool: the pushoff would need the front leg to pull (timings post, simultaneous)
    push: jax.Array  # trailing-leg impulse P of the impulsive pushoff [N s] (0 in other modes)
    front: jax.Array  # front-leg impulse while the trailing leg pushes [N s], < 0 a pull (the collision's for pre)


def post_collision_spring_rate(l, dtheta_s, alpha):
    """The paper's eq. (3): ``r'+ = (l/2) theta_s'- sin(2 alpha)`` for a rigid rear leg."""
    return 0.5 * l * dtheta_s * sin(2.0 * alpha)


def impulsive_pushoff(v, theta_s, p):
    """Kuo (2002) pushoff: an impulse P along the trailing leg just before heel strike,
    ``v' = v + (P/m_b) u(theta_s)``, sized so that ``1/2 m_b (|v'|^2 - |v|^2) = E``:
    ``P/m_b = -(v.u) + sqrt((v.u)^2 + 2 E / m_b)``."""
    along = v @ u(theta_s)
    return v + (-along + jnp.sqrt(along**2 + 2.0 * p.energy / p.m_b)) * u(theta_s)


def pushed_impulse(b, a, energy, m_b):
    """The trailing-leg impulse ``P >= 0`` whose work ``b P + a P^2 / (2 m_b)`` is ``energy`` [N s].

    An impulse ``P u_s`` with a time profile proportional to that of the other impulses of the
    same instant changes the hip velocity linearly in time, so its work is ``P u_s . (v_start +
    v_end) / 2``; with ``v_end`` linear in P that is the quadratic above (``b`` [m/s] and the
    dimensionless ``a`` from the timing). Its non-negative root, written without cancellation:
    ``P = 2 E / (b + sqrt(b^2 + 2 a E / m_b))`` (0 where E = 0 and b <= 0)."""
    den = b + jnp.sqrt(b**2 + 2.0 * a * energy / m_b)
    safe = jnp.where(den > 0, den, 1.0)  # double-where: finite gradients at E = 0
    return jnp.where(den > 0, 2.0 * energy / safe, 0.0)


def heel_strike(y, p, extending):
    """Collision map from the single-support state ``y`` just before heel strike.

    ``extending`` says whether the spring was already extending (SSP) at the strike; if not,
    a spring-mode walker with r0 > 0 releases it now. In impulsive mode the pushoff acts at
    ``p.pushoff_timing`` (module docstring)."""
    theta_s, theta_n = y[0], y[4]
    v = hip_velocity(y, p.l)
    u_s, u_f = u(theta_s), u(theta_n)
    timing = p.pushoff_timing if p.mode == "impulsive" else None
    zero = jnp.zeros_like(theta_s)
    push = zero
    if timing == "pre":
        v_pushed = impulsive_pushoff(v, theta_s, p)
        push = p.m_b * (v_pushed - v) @ u_s
        v = v_pushed
    v_f = v @ u_f
    v_plus = v - v_f * u_f
    loss = 0.5 * p.m_b * v_f**2
    front, flight = -p.m_b * v_f, jnp.asarray(False)
    if timing in ("post", "post_pinned", "simultaneous"):
        c = u_s @ u_f
        across = u_s - c * u_f  # the part of u_s the front leg does not hold: |across|^2 = 1 - c^2
        if timing == "simultaneous":
            # W_P = P u_s . (v- + v+)/2 with v+ = v- - v_f u_f + (P/m_b) across
            push = pushed_impulse(v @ u_s - 0.5 * c * v_f, across @ across, p.energy, p.m_b)
            front = -p.m_b * v_f - push * c
            loss = -0.5 * front * v_f  # minus the front leg's work Q u_f . (v- + v+)/2, with v+ . u_f = 0
            flight = front < 0
        else:
            # The collision above, then W_P = P u_s . (v1 + v2)/2 with v2 = v1 + (P/m_b) across
            push = pushed_impulse(v_plus @ u_s, across @ across, p.energy, p.m_b)
            front = -push * c
            flight = (front < 0) if timing == "post" else jnp.asarray(False)
        v_plus = v_plus + (push / p.m_b) * across
    dr_plus = v_plus @ u_s
    released_now = (p.r0_eff > 0) & jnp.logical_not(extending)
    grazing = v_f**2 <= GRAZING**2 * (v @ v)  # squared: no square root to differentiate at v = 0
    stall = (v_f >= 0) | grazing | (released_now & (dr_plus < 0))
    z = jnp.stack([theta_n, v_plus @ u_perp(theta_n) / p.l])
    return Collision(
        z=z, d=step_length(y, p.l), dr=dr_plus, loss=loss, stall=stall, flight=flight, push=push, front=front
    )
