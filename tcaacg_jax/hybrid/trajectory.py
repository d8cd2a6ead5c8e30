"""Walks (many steps of the map) and the dense trajectory of one stride (paper Fig. 3 insets)."""

from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..model.double_support import double_support_field, rear_leg
from ..model.energy import double_support_energy, single_support_energy
from ..model.single_support import single_support_field
from ..model.spring import impeding_force, propulsive_force
from ..model.status import Status
from .poincare import DEFAULT_CONFIG, check_state, map_step, step, step_forward
from .programs import saved
from .solver import SolverConfig


@saved
@eqx.filter_jit
def simulate(q0, params, n_steps: int, config: SolverConfig = DEFAULT_CONFIG):
    """Walk ``n_steps`` steps from the liftoff state ``q0``.

    Returns ``(qs, infos)``: ``qs`` of shape ``(n_steps + 1, 3)`` (``qs[0] = q0``) and a
    ``StepInfo`` whose fields have shape ``(n_steps,)``. Once a step fails, its status repeats
    for every later step and the state stays at the last good one. Differentiable in forward and
    reverse mode with any ``config`` (each step is ``poincare.step_forward``)."""
    advance = step_forward(map_step, config)
    q0 = jnp.asarray(q0, jnp.float64)

    def one(carry, _):
        q, failed, last = carry
        # Once failed, a step repeats the failing one (same state, same record) without
        # integrating it again; under vmap both branches run, and the cheap one costs nothing.
        q_next, info = jax.lax.cond(failed, lambda: (q, last), lambda: advance(q, params))
        return (q_next, info.status != Status.OK, info), (q_next, info)

    blank = jax.tree_util.tree_map(lambda x: jnp.zeros(x.shape, x.dtype), jax.eval_shape(advance, q0, params)[1])
    _, (qs, infos) = jax.lax.scan(one, (q0, jnp.asarray(False), blank), length=n_steps)
    return jnp.concatenate([q0[None], qs]), infos


@saved
@eqx.filter_jit
def _record(q, params, config):
    return step(q, params, config)


# The dense re-integration of each phase, with what a stride reports along it, as one saved
# program per phase kind: a figure's strides then load their code instead of tracing a solve and
# compiling a handful of eager vmaps for each (the main job's figure, warm: 3.9-4.6 s against 7.2-8.0 s).
@saved
@eqx.filter_jit
def _single_support_dense(t0, t1, y0, params, n: int, extending: bool, config: SolverConfig):
    """A single-support segment at ``n`` times from ``t0`` to ``t1``: ``(ts, ys, F_p, F_i,
    energy)``; ``extending``: the spring extends (SSP; the solver's step is then bounded,
    ``spring_dtmax``)."""
    dtmax = config.spring_dtmax(params) if extending else None
    args = (params, jnp.asarray(extending), None)
    sol = config.solve(single_support_field, t0, t1, y0, args, dtmax=dtmax, ts=jnp.linspace(t0, t1, n))
    along = [jax.vmap(f, (0, None))(sol.ys, params) for f in (propulsive_force, impeding_force, single_support_energy)]
    return sol.ts, sol.ys, *along


@saved
@eqx.filter_jit
def _double_support_dense(t0, t1, z0, params, step_length, n: int, config: SolverConfig):
    """Double support at ``n`` times from ``t0`` to ``t1``: ``(ts, zs, rear leg angle, rear
    leg length, energy)``."""
    sol = config.solve(
        double_support_field,
        t0,
        t1,
        z0,
        (params, step_length),
        dtmax=config.spring_dtmax(params),
        ts=jnp.linspace(t0, t1, n),
    )
    w, r, _, _ = jax.vmap(rear_leg, (0, None, None))(sol.ys, step_length, params)
    energy = jax.vmap(double_support_energy, (0, None, None))(sol.ys, step_length, params)
    return sol.ts, sol.ys, jnp.arctan2(w[:, 0], w[:, 1]), r, energy


@dataclass(frozen=True)
class Stride:
    """One step from liftoff to the next liftoff, sampled densely (numpy arrays).

    ``t`` [s] from liftoff; ``theta_s`` the stance leg of this step (the rear leg during double
    support), ``theta_n`` the swing leg (the front leg during double support), ``r`` the stance
    spring's extension [m]; ``F_p``, ``F_i`` the propulsive and impeding forces on the stance
    spring [N] (single support only, NaN in double support); ``phase`` 0 = SS, 1 = SSP, 2 = DS;
    ``energy`` [J] the mechanical energy each continuous phase conserves (``model/energy.py``).
    Event times [s]: ``trigger_time`` (spring enabled, NaN if never in single support),
    ``pushoff_time``, ``strike_time``, ``liftoff_time``.
    """

    t: np.ndarray
    theta_s: np.ndarray
    theta_n: np.ndarray
    r: np.ndarray
    F_p: np.ndarray
    F_i: np.ndarray
    phase: np.ndarray
    energy: np.ndarray
    trigger_time: float
    pushoff_time: float
    strike_time: float
    liftoff_time: float
    status: int
    pushoff_class: int


def stride(q, params, points_per_phase: int = 200, config: SolverConfig = DEFAULT_CONFIG) -> Stride:
    """Dense trajectory of the step from liftoff state ``q`` (one walker, concrete inputs).

    The step is first taken by the Poincare map, which locates every event; each segment
    between events is then re-integrated with output at ``points_per_phase`` times."""
    check_state(q, params)
    q = jnp.asarray(q, jnp.float64)
    _, info, rec = _record(q, params, config)
    status = int(info.status)
    parts = []
    for i in range(config.max_segments):
        t0, t1 = rec.segments.t0[i], rec.segments.t1[i]
        if not float(t1) > float(t0):
            continue
        extending = bool(rec.segments.extending[i])
        ts, ys, force_p, force_i, energy = _single_support_dense(
            t0, t1, rec.segments.y0[i], params, points_per_phase, extending, config
        )
        ts, ys = np.asarray(ts), np.asarray(ys)
        phase = np.full(len(ts), int(extending))
        parts.append(
            (ts, ys[:, 0], ys[:, 4], ys[:, 2], np.asarray(force_p), np.asarray(force_i), phase, np.asarray(energy))
        )
    if status == Status.OK and float(rec.liftoff_time) > float(rec.strike_time):
        ts, zs, rear_angle, r, energy = _double_support_dense(
            rec.strike_time, rec.liftoff_time, rec.ds_start, params, rec.step_length, points_per_phase, config
        )
        ts, zs = np.asarray(ts), np.asarray(zs)
        nan = np.full(len(ts), np.nan)
        parts.append(
            (ts, np.asarray(rear_angle), zs[:, 0], np.asarray(r), nan, nan, np.full(len(ts), 2), np.asarray(energy))
        )
    columns = [np.concatenate(c) for c in zip(*parts)]
    t, theta_s = columns[0], columns[1]
    single = columns[6] < 2
    margin = theta_s + float(params.trig)  # > 0 once the spring is enabled
    enabled = np.nonzero(single & (margin > 0))[0]
    trigger_time = float("nan")
    if params.mode == "spring" and len(enabled):
        j = enabled[0]
        trigger_time = float(t[0]) if j == 0 else float(np.interp(0.0, margin[j - 1 : j + 1], t[j - 1 : j + 1]))
    return Stride(
        *columns,
        trigger_time=trigger_time,
        pushoff_time=float(info.pushoff_time),
        strike_time=float(rec.strike_time),
        liftoff_time=float(rec.liftoff_time),
        status=status,
        pushoff_class=int(info.pushoff_class),
    )
