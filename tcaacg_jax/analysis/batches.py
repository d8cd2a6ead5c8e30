"""The compiled programs that batched analyses compose on the host, and how they run in blocks.

A compiled program that holds the whole of an analysis (an attractor search: Newton, walks,
Jacobians by forward mode, a polish) inlines a copy of the map's step for each of them, and XLA
compiles each copy: 100-130 s for the attractor search's walks, 47 s for its Newton (one core).
Here each program holds one copy of the step, and the analyses (``attractors``, ``search``)
compose them from the host:

- ``linearised_steps``: one step from each row and its Jacobian (forward mode);
- ``walks``: up to n steps from each row, the last states kept;
- ``newton``: ``gait.fixed_point``'s iteration for period 1, its passes run from the host over
  ``linearised_steps``, so that only the iterations still running take a step.

Each runs in vmapped blocks of a fixed number of rows (``in_blocks``), so one compiled shape
serves every batch size, and the host gathers the rows each stage needs instead of running every
stage in lockstep over a whole block.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..hybrid.blocks import blocks, while_pool
from ..hybrid.poincare import step
from ..hybrid.programs import saved
from .gait import (
    PERIODS,
    FixedPoint,
    newton_next_point,
    newton_pass,
    newton_result,
    newton_running,
    newton_start,
    newton_trial,
    walk_going,
    walk_start,
    walk_step,
)

TAIL = 2 * PERIODS[-1] + 1  # states a walk keeps: the last 2 x 8 + 1 decide its period
# Walks run in queues of ``WALK_QUEUE`` rows, ``WALK_LANES`` at a time (``hybrid.blocks.lane_pool``):
# a lane whose walk has ended (a fall, its steps done, settled) takes the next walk of the queue.
# Vmapped blocks of walks ran until the block's longest walk ended, every lane with it (in a
# 41 x 23 atlas 13 % of the lane-steps of blocks of 64 were of walks still walking), so they were
# cut to blocks of 16, whose steps cost 1.27x those of 64 per walker (docs/performance.md, "Atlas throughput").
WALK_LANES = 16
WALK_QUEUE = 128
NEVER_SETTLES = -np.inf  # the settling tolerance of a walk that walks all its steps


def rows(index):
    """Take the rows ``index`` of an array, on the host (for ``jax.tree_util.tree_map`` over a
    batch): an eager gather of a JAX array is compiled anew for every batch size, and a wave's
    batch sizes differ (3 s of an in-process 41 x 23 atlas's 58 s)."""
    return lambda x: np.asarray(x)[index]


def assign(whole, index, part):
    """``whole[index] = part`` leaf by leaf, for pytrees of numpy arrays of one structure."""
    for w, p in zip(jax.tree_util.tree_leaves(whole), jax.tree_util.tree_leaves(part)):
        w[index] = p


def in_blocks(program, size, batched, *static):
    """``program(*block, *static)`` over the rows of the tuple ``batched`` (pytrees whose leaves
    share a leading axis) in blocks of exactly ``size`` rows (``hybrid.blocks``): one compiled
    shape for any count. Returns the outputs' rows joined, as numpy."""
    return _over_blocks(lambda block, n: program(*block, *static), size, batched)


def in_queues(program, size, batched, *static, progress=None):
    """``program(*queue, n, *static)`` over the rows of ``batched`` as ``in_blocks``, in queues of
    exactly ``size`` rows of which the first ``n`` (traced) are real and the rest padding: one
    compiled program for any count, whose ``hybrid.blocks.lane_pool`` runs only the first ``n``.
    ``progress(rows)``, if given, is called after each queue."""
    return _over_blocks(lambda queue, n: program(*queue, jnp.asarray(n), *static), size, batched, progress)


def _over_blocks(call, size, batched, progress=None):
    count = len(jax.tree_util.tree_leaves(batched)[0])
    parts = []
    for block, padded in blocks(np.arange(count), size):
        out = call(jax.tree_util.tree_map(rows(padded), batched), len(block))
        parts.append(jax.tree_util.tree_map(lambda x, n=len(block): np.asarray(x)[:n], out))
        if progress is not None:
            progress(len(block))
    return jax.tree_util.tree_map(lambda *x: np.concatenate(x), *parts)


@saved
@eqx.filter_jit
def linearised_steps(qs, params, config):
    """One step of the map from each row of ``qs`` (n, 3) for the walkers ``params`` (batch
    (n,)), with its Jacobian by forward mode: ``(G(q) (n, 3), StepInfo (n,), DG(q) (n, 3, 3))``.
    The one program of the batched analyses that differentiates the map."""

    def one(q, p):
        def f(q):
            q_next, info, _ = step(q, p, config)
            return q_next, (q_next, info)

        jac, (q_next, info) = jax.jacfwd(f, has_aux=True)(q)
        return q_next, info, jac

    return jax.vmap(one)(qs, params)


def jacobians(qs, params, config, size):
    """``DG(q)`` at each row of ``qs`` (n, 3), in blocks of ``size``: (n, 3, 3)."""
    return in_blocks(linearised_steps, size, (qs, params), config)[2]


@saved
@eqx.filter_jit
def _walk_queue(qs, params, n_steps, settle_tol, n, config, lanes):
    """``gait.walk_tail`` from the first ``n`` rows (traced: one program for every count up to the
    queue's length), ``lanes`` at a time: ``(states, infos, status)`` of each row."""
    return while_pool(
        lambda row: walk_start(row[0], row[1], config, TAIL),
        lambda w, row: walk_going(w, row[2], row[3]),
        lambda w, row: walk_step(w, row[1], config),
        lambda w: (w.states, w.infos, w.status),
        (qs, params, n_steps, settle_tol), n, lanes,
    )  # fmt: skip


def walks(qs, params, n_steps, settle_tol, config, lanes=WALK_LANES):
    """``gait.walk_tail`` from each row of ``qs`` (n, 3) for the walkers ``params`` (batch (n,)):
    up to ``n_steps[i]`` steps, stopping at a failure or once settled to ``settle_tol[i]``
    (``NEVER_SETTLES``: never), in queues of ``WALK_QUEUE`` rows walked ``lanes`` at a time.
    Returns ``(states (n, TAIL, 3), infos (n, TAIL), status (n,))``, numpy."""
    batched = (qs, params, np.asarray(n_steps, np.int64), np.asarray(settle_tol, np.float64))
    return in_queues(_walk_queue, WALK_QUEUE, batched, config, lanes)


@saved
@eqx.filter_jit
def _newton_passes(states, points, q_next, status, jacobians, tol, max_iter):
    """One pass of ``fixed_point``'s iteration (period 1) per row, the step from ``points`` and
    its Jacobian given: ``(state, running, next point, whether the trial became the best)``."""

    def one(c, q, q_next, status, jac):
        c, better = newton_pass(c, newton_trial(q, q_next - q, jac - jnp.eye(3), status))
        return c, newton_running(c, tol, max_iter), newton_next_point(c), better

    return jax.vmap(one)(states, points, q_next, status, jacobians)


@saved
@eqx.filter_jit
def _newton_results(states, tol):
    return jax.vmap(lambda c: newton_result(c, tol))(states)


def newton(qs, params, config, tol, max_iter, size) -> tuple[FixedPoint, object]:
    """``gait.fixed_point`` of period 1 from each row of ``qs`` (n, 3) for the walkers ``params``
    (batch (n,)), at most ``max_iter`` iterations, in blocks of ``size``: its passes run from the
    host, so that only the iterations still running take a step. Returns the ``FixedPoint``s and
    the ``StepInfo`` of the step from each point, numpy."""
    count = len(qs)
    state = jax.tree_util.tree_map(lambda x: np.repeat(np.asarray(x)[None], count, axis=0), newton_start(jnp.zeros(3)))
    state.best.q[:] = qs
    points, running, infos = np.array(qs, np.float64), np.ones(count, bool), None
    while running.any():
        index = np.flatnonzero(running)
        take = rows(index)
        q_next, info, jac = in_blocks(
            linearised_steps, size, (points[index], jax.tree_util.tree_map(take, params)), config
        )
        passed = (jax.tree_util.tree_map(take, state), points[index], q_next, info.status, jac)
        new, more, after, better = in_blocks(_newton_passes, size, passed, tol, max_iter)
        if infos is None:  # every first trial is the best so far
            infos = jax.tree_util.tree_map(lambda x: np.zeros((count,) + x.shape[1:], x.dtype), info)
        assign(state, index, new)
        assign(infos, index[better], jax.tree_util.tree_map(lambda x: x[better], info))
        running[index], points[index] = more, after
    return in_blocks(_newton_results, size, (state,), tol), infos
