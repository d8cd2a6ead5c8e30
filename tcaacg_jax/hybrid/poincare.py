"""The Poincare map of the walker: one step, liftoff to liftoff.

``G(q) = q+`` with ``q = [theta_s', theta_n, theta_n']`` at liftoff (docs/model.md, "Liftoff and the Poincaré section").
A step is: single support with pushoff (``stance.py``) -> heel strike (``model/heel_strike.py``)
-> double support (``model/double_support.py``, skipped for rigid legs) -> liftoff
(``model/liftoff.py``). The map is a pure function of (q, params): it jits, vmaps over states and
parameters together, and differentiates in forward and reverse mode.

With the default ``SolverConfig(adjoint="forward")`` the solves use ``diffrax.ForwardMode``,
which JAX cannot transpose (reverse mode through ``lax.while_loop``). The public map
(``poincare_map``, ``map_batch``, and ``simulate`` in ``trajectory.py``) therefore carries a
custom JVP rule (``step_forward``): it computes the Jacobian with respect to the inputs that
have tangents in forward mode and returns ``J @ tangent``. That tangent map is linear in the
tangent and everything else depends on the primals only, so JAX can transpose it: ``jax.grad``,
``jax.vjp`` and ``jax.jacrev`` work with the default settings. ``jax.jacfwd`` costs what it did
(one forward-mode pass per input component); a single ``jax.jvp`` now costs one pass per
component of the inputs that carry tangents, rather than one. ``adjoint="reverse"`` (``RecursiveCheckpointAdjoint``)
differentiates the solves in reverse mode directly instead. The internal paths (Newton,
attractors, the atlas) call ``step`` and differentiate it in forward mode themselves.
"""

import functools
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero
from jax.flatten_util import ravel_pytree

from ..model import guards
from ..model.double_support import double_support_field
from ..model.heel_strike import heel_strike
from ..model.liftoff import liftoff_state, min_swing_angle, stance_start
from ..model.params import Params
from ..model.status import PushoffClass, Status
from .blocks import padded
from .programs import saved
from .solver import SolverConfig
from .stance import Segment, single_support

DEFAULT_CONFIG = SolverConfig()


class StepInfo(eqx.Module):
    """What one step reports (scalars per walker; batched under vmap).

    status: ``Status`` code (0 = ok). On failure every other field is a finite placeholder
        (zero) and ``q_next`` is the input state (its non-finite entries zeroed).
    step_length: toe-to-toe distance d at heel strike [m].
    step_time: liftoff-to-liftoff time T [s].
    speed: d / T [m/s].
    impact_loss: 1/2 m_b (v- . u_f)^2 lost at heel strike [J].
    stop_loss: energy lost when the spring hits its compressed stop [J].
    energy_in: energy the actuator puts in per step [J] (1/2 k r0^2, or E).
    mcot: mechanical cost of transport, energy_in / (m_b g d).
    pushoff_class: ``PushoffClass`` (none / trig / ext: the paper's R1 / R2 / R3).
    pushoff_time: time from liftoff at which pushoff began [s] (the heel-strike time for
        post-collision and impulsive pushoff, and in passive mode).
    strike_time: time from liftoff of heel strike [s].
    solver_steps: ODE solver steps the step took (all phases).
    """

    status: jax.Array
    step_length: jax.Array
    step_time: jax.Array
    speed: jax.Array
    impact_loss: jax.Array
    stop_loss: jax.Array
    energy_in: jax.Array
    mcot: jax.Array
    pushoff_class: jax.Array
    pushoff_time: jax.Array
    strike_time: jax.Array
    solver_steps: jax.Array


class StepRecord(NamedTuple):
    """Everything needed to redraw a step densely (``simulate.stride``)."""

    segments: Segment  # single-support segments, stacked (max_segments,)
    strike_state: jax.Array  # y just before heel strike, (6,)
    ds_start: jax.Array  # z = [phi, phi'] just after heel strike, (2,)
    step_length: jax.Array
    strike_time: jax.Array
    liftoff_time: jax.Array


def _double_support_guard(t, z, args):
    p, d = args
    return jnp.minimum(
        jnp.minimum(guards.liftoff_guard(z, d, p), guards.rear_stop_guard(z, d, p)),
        guards.front_load_guard(z, d, p),
    )


@eqx.filter_jit
def step(q, p: Params, config: SolverConfig):
    """One step with its record: ``(q_next, StepInfo, StepRecord)``. Pure and traceable.

    Jitted, so that each of the many places that compose it (Newton, walks, Jacobians,
    ``eval_shape``) reuses one trace of it, and its transformations (vmap, jvp) are cached."""
    t_max = config.max_step_time * guards.time_scale(p)
    y0, valid = stance_start(q, p)
    stance, segments = single_support(y0, p, config, t_max, done=~valid)
    status = jnp.where(
        valid, stance.status, jnp.where(jnp.all(jnp.isfinite(q)), Status.INVALID_STATE, Status.NONFINITE)
    )
    struck = status == Status.OK

    hit = heel_strike(stance.y, p, stance.extending)
    status = jnp.where(struck & hit.stall, Status.STALL, status)
    # An impulsive pushoff that would need the front leg to pull (timings post, simultaneous).
    status = jnp.where((status == Status.OK) & hit.flight, Status.FLIGHT, status)
    # A front leg already in tension when double support would begin: the walker takes off.
    status = jnp.where(
        (status == Status.OK) & (p.r0_eff > 0) & (guards.front_load_guard(hit.z, hit.d, p) <= 0), Status.FLIGHT, status
    )
    in_ds = (status == Status.OK) & (p.r0_eff > 0)

    args = (p, hit.d)
    sol = config.solve(
        double_support_field,
        stance.t,
        jnp.where(in_ds, t_max, stance.t),
        hit.z,
        args,
        _double_support_guard,
        config.spring_dtmax(p),
    )
    t_lift, z_lift = sol.ts[-1], sol.ys[-1]
    happened = config.ended_at_event(sol)
    values = jnp.stack(
        [
            guards.liftoff_guard(z_lift, hit.d, p),
            guards.rear_stop_guard(z_lift, hit.d, p),
            guards.front_load_guard(z_lift, hit.d, p),
        ]
    )
    which = jnp.argmin(values)
    ds_status = jnp.select(
        [~jnp.all(jnp.isfinite(z_lift)), config.ran_to_end(sol), ~happened, which == 1, which == 2],
        [Status.NONFINITE, Status.STALL, Status.SOLVER, Status.STALL, Status.FLIGHT],
        Status.OK,
    )
    status = jnp.where(in_ds, ds_status, status)
    z_lift = jnp.where(in_ds, z_lift, hit.z)
    t_lift = jnp.where(in_ds, t_lift, stance.t)

    q_next = liftoff_state(z_lift, hit.d, p)
    status = jnp.where((status == Status.OK) & (z_lift[0] >= 0), Status.LATE_LIFTOFF, status)
    status = jnp.where((status == Status.OK) & ~jnp.all(jnp.isfinite(q_next)), Status.NONFINITE, status)
    ok = status == Status.OK

    if p.mode == "spring":
        enabled = stance.y[0] + p.trig > 0
        klass = jnp.where(stance.extended, PushoffClass.EXT, jnp.where(enabled, PushoffClass.TRIG, PushoffClass.NONE))
        pushoff_time = jnp.where(stance.extended, stance.pushoff_time, stance.t)
    else:
        klass = jnp.asarray(PushoffClass.NONE)
        pushoff_time = stance.t

    def keep(x):
        return jnp.where(ok, x, jnp.zeros_like(x))

    safe_time = jnp.where(ok, t_lift, 1.0)
    safe_length = jnp.where(ok, hit.d, 1.0)
    energy_in = p.energy_per_step
    info = StepInfo(
        status=status.astype(jnp.int32),
        step_length=keep(hit.d),
        step_time=keep(t_lift),
        speed=keep(safe_length / safe_time),
        impact_loss=keep(hit.loss),
        stop_loss=keep(stance.stop_loss),
        energy_in=keep(energy_in),
        mcot=keep(energy_in / (p.m_b * p.g * safe_length)),
        pushoff_class=jnp.where(ok, klass, 0).astype(jnp.int32),
        pushoff_time=keep(pushoff_time),
        strike_time=keep(stance.t),
        solver_steps=stance.n_steps + jnp.asarray(sol.stats["num_steps"], jnp.int32),
    )
    record = StepRecord(
        segments=segments,
        strike_state=stance.y,
        ds_start=hit.z,
        step_length=hit.d,
        strike_time=stance.t,
        liftoff_time=t_lift,
    )
    # On failure the state stays put (zeros where the input itself was not finite).
    placeholder = jnp.where(jnp.isfinite(q), q, 0.0)
    return jnp.where(ok, q_next, placeholder), info, record


@eqx.filter_jit
def map_step(q, p, config):
    q_next, info, _ = step(q, p, config)
    return q_next, info


def step_forward(fn, config: SolverConfig):
    """``fn(q, p, config)`` (a step of the map, or walk, returning a pytree) made reverse-differentiable.

    With ``adjoint="reverse"`` that is ``fn`` itself. With forward-mode solves it is ``fn`` wrapped
    in a ``jax.custom_jvp`` whose rule builds the Jacobian of the inexact outputs with respect
    to the inputs that carry tangents (``jax.jacfwd``; symbolic zeros leave the others out) and
    returns ``J @ tangent``, which JAX can transpose (see the module docstring). Integer outputs
    (status codes, counts) have zero tangents."""
    if config.adjoint == "reverse":
        return functools.partial(fn, config=config)

    @jax.custom_jvp
    def wrapped(q, p):
        return fn(q, p, config=config)

    @functools.partial(wrapped.defjvp, symbolic_zeros=True)
    def _jvp(primals, tangents):
        leaves, treedef = jax.tree_util.tree_flatten(primals)
        dleaves = jax.tree_util.tree_leaves(tangents, is_leaf=lambda t: isinstance(t, SymbolicZero))
        active = [i for i, t in enumerate(dleaves) if not isinstance(t, SymbolicZero)]
        x, unravel_x = ravel_pytree([leaves[i] for i in active])
        dx, _ = ravel_pytree([dleaves[i] for i in active])

        def flat(x):
            inputs = list(leaves)
            for i, value in zip(active, unravel_x(x)):
                inputs[i] = value
            out = fn(*jax.tree_util.tree_unflatten(treedef, inputs), config=config)
            floats, others = eqx.partition(out, eqx.is_inexact_array)
            return ravel_pytree(floats)[0], (floats, others)

        jac, (floats, others) = jax.jacfwd(flat, has_aux=True)(x)
        dfloats = ravel_pytree(floats)[1](jac @ dx)
        dothers = jax.tree_util.tree_map(SymbolicZero.from_primal_value, others)
        return eqx.combine(floats, others), eqx.combine(dfloats, dothers, is_leaf=lambda t: isinstance(t, SymbolicZero))

    return wrapped


@saved
@eqx.filter_jit
def _map_public(q, p, config):
    """The map as the public functions differentiate it (``step_forward``)."""
    return step_forward(map_step, config)(q, p)


def check_state(q, p: Params) -> None:
    """Raise ValueError unless ``q`` (concrete, shape ``p.shape + (3,)``) is a finite state on
    the Poincare section: ``arccos(l/(l+r0)) <= theta_n < pi/2``."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape != p.shape + (3,):
        raise ValueError(
            f"state q must have shape {p.shape + (3,)} ([theta_s', theta_n, theta_n'] per walker), got {q.shape}"
        )
    if not np.all(np.isfinite(q)):
        raise ValueError(f"state q must be finite, got {q}")
    lo = min_swing_angle(p.on_host())
    theta_n = q[..., 1]
    if np.any((theta_n < lo) | (theta_n >= np.pi / 2)):
        raise ValueError(
            "state q is off the Poincare section: theta_n = q[1] must satisfy "
            f"arccos(l/(l+r0)) = {np.round(lo, 6)} <= theta_n < pi/2, got {theta_n}"
        )


def poincare_map(q, params: Params, config: SolverConfig = DEFAULT_CONFIG):
    """One step of the walker: ``(q_next, StepInfo)``.

    Args:
        q: liftoff state ``[theta_s' (rad/s), theta_n (rad), theta_n' (rad/s)]``, shape (3,).
        params: one walker (``params.shape == ()``). Batch with ``jax.vmap``.
        config: solver settings.

    Concrete inputs are checked (shape, finiteness, on the section) and raise ``ValueError``;
    under ``jit``/``vmap`` a bad state instead returns status ``invalid_state``/``nonfinite``.
    """
    if params.shape != ():
        raise ValueError(
            f"poincare_map takes one walker, but params has batch shape {params.shape}: "
            "use jax.vmap(poincare_map)(qs, params) or tcaacg_jax.map_batch"
        )
    if jnp.shape(q) != (3,):
        raise ValueError(f"state q must have shape (3,) ([theta_s', theta_n, theta_n']), got {jnp.shape(q)}")
    traced = any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves((q, params)))
    if not traced:
        check_state(q, params)
    return _map_public(jnp.asarray(q, jnp.float64), params, config)


@saved
@eqx.filter_jit
def map_batch(qs, params: Params, config: SolverConfig = DEFAULT_CONFIG, chunk: int = 128):
    """The map over a batch: ``qs`` of shape ``(n, 3)``, ``params`` of shape ``(n,)``.

    One jitted program that vmaps over chunks of ``chunk`` members in turn (``lax.map``):
    a vmapped solve runs its members in lockstep until the slowest finishes, and chunks of
    ~128 keep that waste and the working set small (measured in ``benchmarks/bench_map.py``).
    A member that fails carries its status and the others are unaffected."""
    n = qs.shape[0]
    size = min(chunk, n)
    index = padded(np.arange(n), size)  # one chunk shape, one compile
    rows = jax.tree_util.tree_map(lambda x: x[index], (qs, params))
    advance = step_forward(map_step, config)
    out = jax.lax.map(lambda a: advance(a[0], a[1]), rows, batch_size=size)
    return jax.tree_util.tree_map(lambda x: x[:n], out)
