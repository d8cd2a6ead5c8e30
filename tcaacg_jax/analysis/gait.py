"""Gaits: period-P fixed points of the Poincare map, their stability, and walks towards them.

A period-P gait is a fixed point of ``G^P``. ``fixed_point`` refines one by a safeguarded
Newton iteration on ``F(q) = G^P(q) - q`` with the Jacobian by forward-mode autodiff through
the map (events included); its stability is ``max |eig(DG^P)|`` (< 1: stable). One
eigenvalue of DG is exactly zero: the swing leg's velocity is forgotten at each impact. Its
iteration is written one pass at a time (``newton_pass``), so that ``batches.newton`` runs the
same passes from the host. ``walk_tail`` walks from a start and keeps its last states. Finding a
gait from nothing (``find_gait``) is in ``search.py``.
"""

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..hybrid.poincare import DEFAULT_CONFIG, StepInfo, step
from ..hybrid.programs import saved
from ..hybrid.solver import SolverConfig
from ..model.status import Status

PERIODS = (1, 2, 4, 8)
NEWTON_TOL, NEWTON_MAX_ITER = 1e-9, 30  # fixed_point's defaults: the residual it stops at, its iterations


class FixedPoint(eqx.Module):
    """Result of ``fixed_point`` (batched under vmap).

    q: the refined state [theta_s', theta_n, theta_n'] (shape (3,)); residual: ``|G^P(q) - q|``
    (max norm; inf where a step of the orbit fails); converged: residual <= tol and every step walked; iterations: Newton steps;
    eigenvalues: of ``DG^P(q)`` (complex, (3,)); max_abs_eig: their largest modulus; status:
    the first failing step's Status along the orbit (OK when it walks); orbit: ``(states,
    infos)``, the P states q, G(q), ..., G^{P-1}(q) (shape (P, 3)) and their steps' ``StepInfo``
    (fields of shape (P,)), from the evaluation at q (``fixed_point``; ``None`` from
    ``batches.newton``, which returns the steps' infos beside)."""

    q: jax.Array
    residual: jax.Array
    converged: jax.Array
    iterations: jax.Array
    eigenvalues: jax.Array
    max_abs_eig: jax.Array
    status: jax.Array
    orbit: tuple | None = None


def orbit_steps(q, params, period: int, config: SolverConfig = DEFAULT_CONFIG, length: int | None = None):
    """P steps of the map from q: ``(G^P(q), status, states, infos)``; status is the first
    failure's (or OK), ``states`` the P states q, G(q), ..., G^{P-1}(q) (shape (P, 3)) and
    ``infos`` the P steps' ``StepInfo`` (fields of shape (P,)). With ``length`` (static, at least
    P) the period may be traced: ``states`` and ``infos`` then have ``length`` rows, those from P
    on zero (a ``while_loop``: forward mode only)."""

    def one(carry, _):
        q, status = carry
        q_next, info, _ = step(q, params, config)
        status = jnp.where(status == Status.OK, info.status, status)
        return (q_next, status), (q, info)

    start = (q, jnp.asarray(Status.OK, jnp.int32))
    if length is None:
        (q_p, status), (states, infos) = jax.lax.scan(one, start, length=period)
        return q_p, status, states, infos

    def body(c):
        j, carry, states, infos = c
        carry, (state, info) = one(carry, None)
        rows = jax.tree_util.tree_map(lambda b, x: b.at[j].set(x), (states, infos), (state, info))
        return (j + 1, carry) + rows

    shapes = jax.eval_shape(lambda: one(start, None)[1])
    states, infos = jax.tree_util.tree_map(lambda s: jnp.zeros((length,) + s.shape, s.dtype), shapes)
    _, (q_p, status), states, infos = jax.lax.while_loop(lambda c: c[0] < period, body, (0, start, states, infos))
    return q_p, status, states, infos


@saved
@eqx.filter_jit
def return_map(q, params, period: int, config: SolverConfig = DEFAULT_CONFIG):
    """``(G^P(q), status)``: P steps of the map; status is the first failure's (or OK)."""
    q_p, status, _, _ = orbit_steps(q, params, period, config)
    return q_p, status


@saved
@eqx.filter_jit
def fixed_point(
    q0,
    params,
    period: int = 1,
    config: SolverConfig = DEFAULT_CONFIG,
    tol: float = NEWTON_TOL,
    max_iter: int = NEWTON_MAX_ITER,
) -> FixedPoint:
    """Newton's method for ``G^P(q) = q`` from ``q0``, with backtracking.

    Each iteration solves ``(DG^P - I) dq = -(G^P(q) - q)`` and takes the longest of the steps
    ``dq, dq/2, ..., dq/16`` that walks and reduces the residual; it stops when the residual is
    below ``tol``, after ``max_iter`` iterations, when no step helps, or at once when the step
    from ``q0`` itself fails. Jit/vmap-able; needs a
    forward-mode config (the default). Jitted (``period``, ``config``, ``tol``, ``max_iter``
    static): called eagerly, its ``while_loop`` would be compiled again at every call."""

    def orbit(q):
        q_p, status, states, infos = orbit_steps(q, params, period, config)
        return q_p - q, (q_p - q, status, (states, infos))

    def trial_at(q):
        jac, (res, status, steps) = jax.jacfwd(orbit, has_aux=True)(q)
        return newton_trial(q, res, jac, status, steps)

    q0 = jnp.asarray(q0, jnp.float64)
    # The orbit's states and infos ride along with the best trial, so that a caller needs no
    # second program to measure the gait (``search.describe``).
    blank = jax.tree_util.tree_map(lambda s: jnp.zeros(s.shape, s.dtype), jax.eval_shape(orbit, q0)[1][2])
    state = jax.lax.while_loop(
        lambda c: newton_running(c, tol, max_iter),
        lambda c: newton_pass(c, trial_at(newton_next_point(c)))[0],
        newton_start(q0, blank),
    )
    return newton_result(state, tol)


# ----- the Newton iteration of ``fixed_point``, one pass at a time --------------------------------
# One loop, one evaluation of G^P and its Jacobian per pass, so the map is traced once: a pass
# tries best.q + scale dq; a trial that lowers the residual ends the Newton step (the next step
# starts at scale 1), one that does not halves the scale, down to 1/16, after which the iteration
# is stuck. The first pass evaluates q0 itself. ``attractors`` runs the same passes from the host.


class NewtonState(NamedTuple):
    """Where a ``fixed_point`` iteration stands: ``iterations`` Newton steps taken, whether the
    first pass ran (``started``) and no step helped (``stuck``), the best trial so far, its
    Newton step ``dq`` and the scale of the next trial."""

    iterations: jax.Array
    started: jax.Array
    stuck: jax.Array
    best: "_Trial"
    dq: jax.Array
    scale: jax.Array


def newton_start(q0, orbit=None) -> NewtonState:
    """The state before the first pass, which evaluates ``q0`` (shape (3,)); ``orbit``: a blank
    of the orbit the trials carry, if they do (``newton_trial``)."""
    blank = _Trial(jnp.zeros(3), jnp.zeros((3, 3)), jnp.asarray(Status.OK, jnp.int32), jnp.asarray(jnp.inf), q0, orbit)
    return NewtonState(jnp.asarray(0), jnp.asarray(False), jnp.asarray(False), blank, jnp.zeros(3), jnp.asarray(1.0))


def newton_trial(q, res, jac, status, orbit=None) -> "_Trial":
    """The trial at ``q``: ``res = G^P(q) - q``, ``jac`` its Jacobian, ``status`` the orbit's,
    ``orbit`` (optional) its states and infos, kept with the best trial."""
    norm = jnp.where(status == Status.OK, jnp.max(jnp.abs(res)), jnp.inf)
    return _Trial(res, jac, status, norm, q, orbit)


def newton_next_point(c: NewtonState):
    """Where the next pass evaluates: ``best.q + scale dq``."""
    return c.best.q + c.scale * c.dq


def newton_running(c: NewtonState, tol, max_iter):
    """Whether another pass is due."""
    return ~c.started | ((c.best.norm > tol) & (c.iterations < max_iter) & ~c.stuck)


def newton_pass(c: NewtonState, trial) -> tuple[NewtonState, jax.Array]:
    """The state after evaluating ``trial`` at ``newton_next_point(c)``, and whether the trial
    became the best."""
    better = ~c.started | (trial.norm < c.best.norm)
    # A start whose own step fails leaves Newton nothing to go by (no residual; the Jacobian is
    # a failed step's), so it stops there instead of halving a step along that Jacobian: on the
    # paper grid's atlas none of 862 such starts converged, in 5 more passes each.
    give_up = (~better & (c.scale <= 1 / 16)) | (~c.started & ~jnp.isfinite(trial.norm))
    best = jax.tree_util.tree_map(lambda a, b: jnp.where(better, a, b), trial, c.best)
    dq = jnp.linalg.solve(best.jac, -best.res)
    dq = jnp.where(better, jnp.where(jnp.all(jnp.isfinite(dq)), dq, jnp.zeros_like(dq)), c.dq)
    scale = jnp.where(better, 1.0, c.scale / 2)
    iterations = c.iterations + jnp.where(give_up | (c.started & better), 1, 0)
    return NewtonState(iterations, jnp.asarray(True), give_up, best, dq, scale), better


def newton_result(c: NewtonState, tol) -> FixedPoint:
    """The ``FixedPoint`` of a finished iteration."""
    eigenvalues = jnp.linalg.eigvals(c.best.jac + jnp.eye(3))
    return FixedPoint(
        q=c.best.q,
        residual=c.best.norm,
        converged=c.best.norm <= tol,
        iterations=c.iterations,
        eigenvalues=eigenvalues,
        max_abs_eig=jnp.max(jnp.abs(eigenvalues)),
        status=c.best.status,
        orbit=c.best.orbit,
    )


class _Trial(NamedTuple):
    """One evaluation of Newton's function at ``q``: ``G^P(q) - q``, its Jacobian, the orbit's
    status, the residual's max norm (inf where a step fails) and, where the caller keeps it, the
    orbit's ``(states, infos)``."""

    res: jax.Array
    jac: jax.Array
    status: jax.Array
    norm: jax.Array
    q: jax.Array
    orbit: tuple | None = None


class Walk(NamedTuple):
    """A walk in progress (``walk_tail``): ``i`` steps taken, ``q`` the last good state, ``states``
    the last ``keep`` states (oldest first), ``infos`` the StepInfo of the first ``keep`` steps,
    ``status`` the last step's."""

    i: jax.Array
    q: jax.Array
    states: jax.Array
    infos: StepInfo
    status: jax.Array


def walk_start(q, params, config, keep: int) -> Walk:
    """A walk of ``keep`` kept states from q, no step taken."""
    info_shape = jax.eval_shape(lambda q: step(q, params, config)[1], q)
    infos = jax.tree_util.tree_map(lambda s: jnp.zeros((keep,) + s.shape, s.dtype), info_shape)
    q = jnp.asarray(q, jnp.float64)
    return Walk(jnp.asarray(0), q, jnp.tile(q, (keep, 1)), infos, jnp.asarray(Status.OK, jnp.int32))


def walk_going(w: Walk, n_steps, settle_tol=None):
    """Whether the walk takes another step: fewer than ``n_steps`` taken, the last walked, and, with
    ``settle_tol``, not settled yet (``settled_period`` of its states is not 0)."""
    keep = w.states.shape[0]
    settled = jnp.asarray(False)
    if settle_tol is not None:
        errors = [jnp.max(jnp.abs(w.states[keep - p :] - w.states[keep - 2 * p : keep - p])) for p in PERIODS]
        settled = (w.i >= keep) & (jnp.min(jnp.stack(errors)) <= settle_tol)
    return (w.i < n_steps) & (w.status == Status.OK) & ~settled


def walk_step(w: Walk, params, config) -> Walk:
    """The walk one step on; a failed step leaves ``q`` and ``states`` where they were."""
    keep = w.states.shape[0]
    q_next, info, _ = step(w.q, params, config)
    ok = info.status == Status.OK
    infos = jax.tree_util.tree_map(
        lambda b, x: jnp.where(w.i < keep, b.at[jnp.minimum(w.i, keep - 1)].set(x), b), w.infos, info
    )
    return Walk(
        w.i + 1,
        jnp.where(ok, q_next, w.q),
        jnp.where(ok, jnp.roll(w.states, -1, axis=0).at[-1].set(q_next), w.states),
        infos,
        info.status.astype(jnp.int32),
    )


def walk_tail(q, params, n_steps, config, keep: int, settle_tol: float | None = None):
    """Up to ``n_steps`` (traced) steps from q, stopping at the first failure and, with
    ``settle_tol``, once the walk has settled (``settled_period`` of the last ``keep >= 17``
    states is not 0); under vmap the loop ends when every walker has finished, so falls cost
    little. Returns the last ``keep`` states ``(keep, 3)`` (oldest first; the last row is the
    last good state), the StepInfo of the first ``keep`` steps (rows past the last step are
    zero) and the status (OK, or the failure's)."""
    w = jax.lax.while_loop(
        lambda w: walk_going(w, n_steps, settle_tol),
        lambda w: walk_step(w, params, config),
        walk_start(q, params, config, keep),
    )
    return w.states, w.infos, w.status


def settled_period(qs: np.ndarray, tol: float) -> int:
    """The smallest P in (1, 2, 4, 8) with ``|q[-1-i] - q[-1-i-P]| <= tol`` for the last P
    states of a walk ``qs`` of shape (n, 3), or 0 if it has not settled."""
    for period in PERIODS:
        if len(qs) < 2 * period + 1:
            break
        if np.max(np.abs(qs[-period:] - qs[-2 * period : -period])) <= tol:
            return period
    return 0
