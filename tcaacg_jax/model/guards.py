"""Event guards: real-valued functions that are positive before their event and cross to
zero at it (each is used with ``direction=False``, a downward crossing).

Every guard is continuous where it crosses zero, so diffrax's root finder locates the event
time exactly and gradients flow through it (implicit function theorem). Guards are made
dimensionless (angles in rad, lengths over l, forces over m_b g, rates times sqrt(l/g)) so
several can be compared: a phase's solve stops at the first zero of their minimum, and the
guard that is (nearly) zero there says which event it was.
"""

import jax.numpy as jnp

from .double_support import front_leg_load, rear_leg
from .geometry import swing_foot_height
from .params import namespace
from .single_support import stance_load
from .spring import impeding_force, propulsive_force


def time_scale(p):
    """``sqrt(l/g)`` [s], the pendulum time scale."""
    return namespace(p.l).sqrt(p.l / p.g)


def fall_back_guard(y, p):
    """``theta_s' sqrt(l/g)``: the stance leg stops (it can only do so before the apex)."""
    return y[1] * time_scale(p)


def stance_load_guard(y, p, extending):
    """Stance-leg load over m_b g: the rigid-leg load in SS; in SSP the spring force, which
    reaches zero when the spring is spent (r = r0). Either zero is a ``flight`` failure."""
    return stance_load(y, p, extending) / (p.m_b * p.g)


def pushoff_conditions(y, p):
    """The two conditions of the pushoff start, each <= 0 when met: ``-(theta_s + trig)`` (the
    spring is enabled, ``-theta_s < trig``) and ``(F_i - F_p) / (m_b g)`` (the spring force beats
    the leg load, ``F_p > F_i``)."""
    return -(y[0] + p.trig), (impeding_force(y, p) - propulsive_force(y, p)) / (p.m_b * p.g)


def pushoff_guard(y, p):
    """The later of the ``pushoff_conditions``, their max: <= 0 exactly when both are met. A max of
    two continuous functions, so it is continuous whichever condition comes last."""
    return jnp.maximum(*pushoff_conditions(y, p))


def compressed_stop_guard(r, p):
    """``r / l``: zero when the spring returns to its compressed stop.

    Pushoff (and post-collision double support) starts at r = 0 moving up; ``SolverConfig.solve``
    counts a guard's value at the start of a solve as positive, so the start is not taken for a
    return to the stop."""
    return r / p.l


UNARMED, SCUFFING, ARMED = 0, 1, 2


def swing_guard(y, p, swing):
    """Heel-strike guard with its arming (docs/model.md, "Heel-strike arming"), by swing phase:

    ``UNARMED``: ``theta_n``, whose zero (the swing leg passing the vertical) arms the guard;
    ``SCUFFING``: ``-H/l`` while the swing foot is below ground mid-stance (ignored, as in
    McGeer 1990 and Garcia et al. 1998), zero when it clears the ground; ``ARMED``: ``H/l``,
    whose downward zero is heel strike. H is the swing-foot height. Arming is an event of its
    own so that the strike guard never switches on while negative."""
    height = swing_foot_height(y, p.l) / p.l
    return jnp.select([swing == UNARMED, swing == SCUFFING], [y[4], -height], height)


def liftoff_guard(z, d, p):
    """``(r0 - r) / l`` in double support: zero when the rear spring reaches its rest length."""
    return (p.r0 - rear_leg(z, d, p)[1]) / p.l


def rear_stop_guard(z, d, p):
    """The rear spring back at its compressed stop in double support (``stall``)."""
    return compressed_stop_guard(rear_leg(z, d, p)[1], p)


def front_load_guard(z, d, p):
    """Front-leg load over m_b g in double support (``flight`` when it reaches zero)."""
    return front_leg_load(z, d, p) / (p.m_b * p.g)
