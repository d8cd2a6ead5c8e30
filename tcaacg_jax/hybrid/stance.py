"""Single support from liftoff to heel strike, pushoff included, as a fixed number of
event-delimited segments (``lax.scan``, so the step stays reverse- and forward-differentiable
and vmappable).

Within a segment the discrete mode is fixed: whether the spring is extending (SS or SSP) and
the swing phase of the heel-strike guard (``guards.swing_guard``). The solve stops at the first zero of the minimum of
the active guards (``guards.py``); the guard that is zero says what happened:

    fall_back -> failure          flight -> failure
    swing     -> unarmed: the swing leg passed the vertical, arm (scuffing if the foot is
                 below ground); scuffing: the foot cleared the ground, armed;
                 armed: heel strike, single support ends
    pushoff   -> SSP starts       stop   -> spring back at r = 0, 1/2 m_b r'^2 lost, SS again
    trigger   -> the spring is enabled (-theta_s < trig), latched; SSP starts there if F_p > F_i

At the start of every segment the failure guards and the pushoff condition are tested, so a
walker whose spring is enabled while F_p > F_i already holds starts pushing at once (docs/model.md,
"Phases" 2). The trigger is an event of its own because the pushoff guard, the later of the two
conditions, is negative only while both hold: where F_p falls below F_i within a solver step of
the trigger, a step could span that window and miss the pushoff (docs/model.md, "The pushoff event").
Members that have finished integrate over an empty interval (t1 = t0).
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
from equinox.internal import unvmap_any

from ..model import guards
from ..model.geometry import swing_foot_height
from ..model.single_support import single_support_field
from ..model.status import Status

FALL, LOAD, SWING, PUSH, STOP, TRIGGER = range(6)
UNWATCHED, WATCHED, ENABLED = range(3)  # the trigger: not yet (its guard off, on), spring enabled
_INACTIVE = 1e6  # value of a guard that cannot fire in the current mode


class Stance(NamedTuple):
    """State of the single-support integration, carried from segment to segment."""

    t: jax.Array  # time since liftoff [s]
    y: jax.Array  # [theta_s, theta_s', r, r', theta_n, theta_n'], shape (6,)
    extending: jax.Array  # bool: in SSP
    swing: jax.Array  # int: guards.UNARMED / SCUFFING / ARMED
    done: jax.Array  # bool: struck or failed
    status: jax.Array  # int Status (OK while running or struck)
    extended: jax.Array  # bool: SSP happened during this stance
    enabled: jax.Array  # bool: the trigger has enabled the spring (latched)
    pushoff_time: jax.Array  # time SSP first began [s] (0 until it does)
    stop_loss: jax.Array  # energy lost at the spring's compressed stop [J]
    n_steps: jax.Array  # solver steps taken


class Segment(NamedTuple):
    """One segment, for dense re-integration (``stride``): start time/state, end time, mode."""

    t0: jax.Array
    t1: jax.Array
    y0: jax.Array
    extending: jax.Array


def pushoff_possible(p):
    """The spring can push only in spring mode with some precompression."""
    return (p.r0 > 0) if p.mode == "spring" else jnp.asarray(False)


def stance_guards(y, p, extending, swing, trigger_mode):
    """All single-support guards ``[fall, load, swing, pushoff, stop, trigger]``; inactive ones
    large. ``trigger_mode`` is ``ENABLED`` once the trigger has enabled the spring (latched), then
    the pushoff guard is the force condition alone; before, it is the later of the two
    conditions, and the trigger guard is active only in a segment that started with F_p > F_i
    (``WATCHED``): there F_p can fall below F_i again within a solver step of the trigger, and a
    step spanning that window would miss the pushoff (module docstring). At a trigger instant
    where F_p > F_i the two guards are equal and the pushoff (the lower index) is what happened."""
    inactive = jnp.asarray(_INACTIVE)
    possible = ~extending & pushoff_possible(p)
    enable, force = guards.pushoff_conditions(y, p)
    push = jnp.where(possible, jnp.where(trigger_mode == ENABLED, force, guards.pushoff_guard(y, p)), inactive)
    trigger = jnp.where(possible & (trigger_mode == WATCHED), enable, inactive)
    stop = jnp.where(extending, guards.compressed_stop_guard(y[2], p), inactive)
    return jnp.stack(
        [
            guards.fall_back_guard(y, p),
            guards.stance_load_guard(y, p, extending),
            guards.swing_guard(y, p, swing),
            push,
            stop,
            trigger,
        ]
    )


def _first_event(t, y, args):
    p, extending, swing, trigger_mode = args
    return jnp.min(stance_guards(y, p, extending, swing, trigger_mode))


def _trigger_mode(enabled, force):
    """The trigger's mode for a segment starting with ``enabled`` and the force condition
    ``force`` (<= 0: F_p > F_i)."""
    return jnp.where(enabled, ENABLED, jnp.where(force <= 0, WATCHED, UNWATCHED)).astype(jnp.int32)


def _armed(y, p):
    """Swing phase once the swing leg has passed the vertical: scuffing or armed."""
    return jnp.where(swing_foot_height(y, p.l) < 0, guards.SCUFFING, guards.ARMED).astype(jnp.int32)


def _segment(p, config, t_max):
    def body(s: Stance, _):
        # Skip the whole segment once every member of the batch is done (the segment count
        # is a fixed bound; most steps need three or four).
        return jax.lax.cond(unvmap_any(~s.done), integrate, skip, s)

    def skip(s: Stance):
        return s, Segment(t0=s.t, t1=s.t, y0=s.y, extending=s.extending)

    def integrate(s: Stance):
        enable, force = guards.pushoff_conditions(s.y, p)
        enabled = s.enabled | (enable <= 0)
        trigger_mode = _trigger_mode(enabled, force)
        g0 = stance_guards(s.y, p, s.extending, s.swing, trigger_mode)
        fell, flew = g0[FALL] <= 0, g0[LOAD] <= 0
        failed_now = ~s.done & (fell | flew)
        status = jnp.where(failed_now, jnp.where(fell, Status.FALL_BACK, Status.FLIGHT), s.status).astype(jnp.int32)
        running = ~s.done & ~failed_now
        push_now = running & ~s.extending & (g0[PUSH] <= 0)
        extending = s.extending | push_now
        pushoff_time = jnp.where(push_now & ~s.extended, s.t, s.pushoff_time)
        swing = jnp.where(running & (s.swing == guards.UNARMED) & (g0[SWING] <= 0), _armed(s.y, p), s.swing)

        args = (p, extending, swing, trigger_mode)
        dtmax = jnp.where(extending, config.spring_dtmax(p), t_max)
        sol = config.solve(single_support_field, s.t, jnp.where(running, t_max, s.t), s.y, args, _first_event, dtmax)
        t_end, y_end = sol.ts[-1], sol.ys[-1]
        happened = running & config.ended_at_event(sol)
        timed_out = running & config.ran_to_end(sol)
        solver_failed = running & ~happened & ~timed_out
        finite = jnp.all(jnp.isfinite(y_end)) & jnp.isfinite(t_end)
        y_end = jnp.where(running & finite, y_end, s.y)
        t_end = jnp.where(running & finite, t_end, s.t)

        which = jnp.argmin(stance_guards(y_end, p, extending, swing, trigger_mode))
        on = happened & finite
        swung = on & (which == SWING)
        struck = swung & (swing == guards.ARMED)
        pushed = on & (which == PUSH)
        stopped = on & (which == STOP)
        triggered = on & (which == TRIGGER)
        status = jnp.select(
            [running & ~finite, solver_failed, timed_out, on & (which == FALL), on & (which == LOAD)],
            [Status.NONFINITE, Status.SOLVER, Status.NO_STRIKE, Status.FALL_BACK, Status.FLIGHT],
            status,
        ).astype(jnp.int32)
        stop_loss = s.stop_loss + jnp.where(stopped, 0.5 * p.m_b * y_end[3] ** 2, 0.0)
        y_next = jnp.where(stopped, y_end.at[2:4].set(0.0), y_end)
        new = Stance(
            t=t_end,
            y=y_next,
            extending=jnp.where(stopped, False, extending | pushed),
            swing=jnp.where(
                swung & (swing == guards.UNARMED), _armed(y_end, p), jnp.where(swung, guards.ARMED, swing)
            ).astype(jnp.int32),
            done=s.done | failed_now | (running & (status != Status.OK)) | struck,
            status=status,
            extended=s.extended | push_now | pushed,
            enabled=enabled | triggered,
            pushoff_time=jnp.where(pushed & ~(s.extended | push_now), t_end, pushoff_time),
            stop_loss=stop_loss,
            n_steps=s.n_steps + jnp.asarray(sol.stats["num_steps"], jnp.int32),
        )
        return new, Segment(t0=s.t, t1=t_end, y0=s.y, extending=extending)

    return body


def stance_start_state(y0, done) -> Stance:
    """The ``Stance`` at liftoff (t = 0) from ``y0``: SS, unarmed, nothing lost yet; ``done``
    marks a member not to be integrated at all (an invalid start state)."""
    zero = jnp.zeros((), y0.dtype)
    return Stance(
        t=zero,
        y=y0,
        extending=jnp.asarray(False),
        swing=jnp.asarray(guards.UNARMED, jnp.int32),
        done=done,
        status=jnp.asarray(Status.OK, jnp.int32),
        extended=jnp.asarray(False),
        enabled=jnp.asarray(False),
        pushoff_time=zero,
        stop_loss=zero,
        n_steps=jnp.asarray(0, jnp.int32),
    )


def single_support(y0, p, config, t_max, done):
    """Integrate single support from ``y0`` (at t = 0) to heel strike or failure.

    Returns the final ``Stance`` (``y`` is the state just before heel strike when ``status`` is
    OK; ``extending`` tells whether the spring was extending then) and the ``Segment`` record.
    ``done`` marks members that are not to be integrated at all (invalid start states)."""
    start = stance_start_state(y0, done)
    final, segments = jax.lax.scan(_segment(p, config, t_max), start, length=config.max_segments)
    unfinished = ~final.done
    final = final._replace(
        done=jnp.asarray(True),
        status=jnp.where(unfinished, Status.NO_STRIKE, final.status).astype(jnp.int32),
    )
    return final, segments
