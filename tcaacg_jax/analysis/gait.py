"""Gaits: period-P fixed points of the Poincare map, their stability, and finding them.

A period-P gait is a fixed point of ``G^P``. ``fixed_point`` refines one by a safeguarded
Newton iteration on ``F(q) = G^P(q) - q`` with the Jacobian by forward-mode autodiff through
the map (events included); its stability is ``max |eig(DG^P)|`` (< 1: stable). One
eigenvalue of DG is exactly zero: the swing leg's velocity is forgotten at each impact.
``find_gait`` is what ``tcaacg walk`` does: iterate from a start until the walk settles, else
search a coarse set of starts on the section, then refine with Newton (docs/model.md, "Finding
gaits": basins are small).
"""

from dataclasses import dataclass, field
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..hybrid.blocks import blocks
from ..hybrid.poincare import DEFAULT_CONFIG, step
from ..hybrid.programs import saved
from ..hybrid.solver import SolverConfig
from ..hybrid.trajectory import simulate
from ..model.guards import time_scale
from ..model.liftoff import min_swing_angle
from ..model.status import PUSHOFF_CLASS_NAMES, Status

PERIODS = (1, 2, 4, 8)
NEWTON_BLOCK = 32  # starts per compiled Newton batch of find_gait's last resort


class FixedPoint(eqx.Module):
    """Result of ``fixed_point`` (batched under vmap).

    q: the refined state [theta_s', theta_n, theta_n'] (shape (3,)); residual: ``|G^P(q) - q|``
    (max norm; inf where a step of the orbit fails); converged: residual <= tol and every step walked; iterations: Newton steps;
    eigenvalues: of ``DG^P(q)`` (complex, (3,)); max_abs_eig: their largest modulus; status:
    the first failing step's Status along the orbit (OK when it walks)."""

    q: jax.Array
    residual: jax.Array
    converged: jax.Array
    iterations: jax.Array
    eigenvalues: jax.Array
    max_abs_eig: jax.Array
    status: jax.Array


def orbit_steps(q, params, period: int, config: SolverConfig = DEFAULT_CONFIG):
    """P steps of the map from q: ``(G^P(q), status, states, infos)``; status is the first
    failure's (or OK), ``states`` the P states q, G(q), ..., G^{P-1}(q) (shape (P, 3)) and
    ``infos`` the P steps' ``StepInfo`` (fields of shape (P,))."""

    def one(carry, _):
        q, status = carry
        q_next, info, _ = step(q, params, config)
        status = jnp.where(status == Status.OK, info.status, status)
        return (q_next, status), (q, info)

    (q_p, status), (states, infos) = jax.lax.scan(one, (q, jnp.asarray(Status.OK, jnp.int32)), length=period)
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
    q0, params, period: int = 1, config: SolverConfig = DEFAULT_CONFIG, tol: float = 1e-9, max_iter: int = 30
) -> FixedPoint:
    """Newton's method for ``G^P(q) = q`` from ``q0``, with backtracking.

    Each iteration solves ``(DG^P - I) dq = -(G^P(q) - q)`` and takes the longest of the steps
    ``dq, dq/2, ..., dq/16`` that walks and reduces the residual; it stops when the residual is
    below ``tol``, after ``max_iter`` iterations, or when no step helps. Jit/vmap-able; needs a
    forward-mode config (the default). Jitted (``period``, ``config``, ``tol``, ``max_iter``
    static): called eagerly, its ``while_loop`` would be compiled again at every call."""

    def trial_at(q):
        def f(q):
            q_p, status = return_map(q, params, period, config)
            return q_p - q, (q_p - q, status)

        jac, (res, status) = jax.jacfwd(f, has_aux=True)(q)
        return newton_trial(q, res, jac, status)

    q0 = jnp.asarray(q0, jnp.float64)
    state = jax.lax.while_loop(
        lambda c: newton_running(c, tol, max_iter),
        lambda c: newton_pass(c, trial_at(newton_next_point(c)))[0],
        newton_start(q0),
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


def newton_start(q0) -> NewtonState:
    """The state before the first pass, which evaluates ``q0`` (shape (3,))."""
    blank = _Trial(jnp.zeros(3), jnp.zeros((3, 3)), jnp.asarray(Status.OK, jnp.int32), jnp.asarray(jnp.inf), q0)
    return NewtonState(jnp.asarray(0), jnp.asarray(False), jnp.asarray(False), blank, jnp.zeros(3), jnp.asarray(1.0))


def newton_trial(q, res, jac, status) -> "_Trial":
    """The trial at ``q``: ``res = G^P(q) - q``, ``jac`` its Jacobian, ``status`` the orbit's."""
    norm = jnp.where(status == Status.OK, jnp.max(jnp.abs(res)), jnp.inf)
    return _Trial(res, jac, status, norm, q)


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
    give_up = ~better & (c.scale <= 1 / 16)
    best = jax.tree_util.tree_map(lambda a, b: jnp.where(better, a, b), trial, c.best)
    dq = jnp.linalg.solve(best.jac, -best.res)
    dq = jnp.where(better, jnp.where(jnp.all(jnp.isfinite(dq)), dq, jnp.zeros_like(dq)), c.dq)
    scale = jnp.where(better, 1.0, c.scale / 2)
    iterations = c.iterations + jnp.where(c.started & (better | give_up), 1, 0)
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
    )


class _Trial(NamedTuple):
    """One evaluation of Newton's function at ``q``: ``G^P(q) - q``, its Jacobian, the orbit's
    status and the residual's max norm (inf where a step fails)."""

    res: jax.Array
    jac: jax.Array
    status: jax.Array
    norm: jax.Array
    q: jax.Array


def walk_tail(q, params, n_steps, config, keep: int, settle_tol: float | None = None):
    """Up to ``n_steps`` (traced) steps from q, stopping at the first failure and, with
    ``settle_tol``, once the walk has settled (``settled_period`` of the last ``keep >= 17``
    states is not 0); under vmap the loop ends when every walker has finished, so falls cost
    little. Returns the last ``keep`` states ``(keep, 3)`` (oldest first; the last row is the
    last good state), the StepInfo of the first ``keep`` steps (rows past the last step are
    zero) and the status (OK, or the failure's)."""
    info_shape = jax.eval_shape(lambda q: step(q, params, config)[1], q)
    infos = jax.tree_util.tree_map(lambda s: jnp.zeros((keep,) + s.shape, s.dtype), info_shape)

    def settled(i, states):
        if settle_tol is None:
            return jnp.asarray(False)
        errors = [jnp.max(jnp.abs(states[keep - p :] - states[keep - 2 * p : keep - p])) for p in PERIODS]
        return (i >= keep) & (jnp.min(jnp.stack(errors)) <= settle_tol)

    def cond(c):
        i, _, states, _, status = c
        return (i < n_steps) & (status == Status.OK) & ~settled(i, states)

    def body(c):
        i, q, states, infos, _ = c
        q_next, info, _ = step(q, params, config)
        ok = info.status == Status.OK
        q = jnp.where(ok, q_next, q)
        states = jnp.where(ok, jnp.roll(states, -1, axis=0).at[-1].set(q_next), states)
        infos = jax.tree_util.tree_map(
            lambda b, x: jnp.where(i < keep, b.at[jnp.minimum(i, keep - 1)].set(x), b), infos, info
        )
        return i + 1, q, states, infos, info.status.astype(jnp.int32)

    q = jnp.asarray(q, jnp.float64)
    start = (0, q, jnp.tile(q, (keep, 1)), infos, jnp.asarray(Status.OK, jnp.int32))
    _, _, states, infos, status = jax.lax.while_loop(cond, body, start)
    return states, infos, status


@saved
@eqx.filter_jit
def _fixed_points_batch(qs, params, period, config):
    return jax.vmap(lambda q: fixed_point(q, params, period, config))(qs)


@saved
@eqx.filter_jit
def _walks_batch(qs, params, n, config, tol):
    return jax.vmap(lambda q: walk_tail(q, params, n, config, 2 * PERIODS[-1] + 1, tol))(qs)


def settled_period(qs: np.ndarray, tol: float) -> int:
    """The smallest P in (1, 2, 4, 8) with ``|q[-1-i] - q[-1-i-P]| <= tol`` for the last P
    states of a walk ``qs`` of shape (n, 3), or 0 if it has not settled."""
    for period in PERIODS:
        if len(qs) < 2 * period + 1:
            break
        if np.max(np.abs(qs[-period:] - qs[-2 * period : -period])) <= tol:
            return period
    return 0


def default_start(params) -> np.ndarray:
    """A liftoff state typical of real gaits (docs/model.md, "Finding gaits"): theta_s' ~ 0.4 sqrt(g/l), the
    stance leg starting at -0.3 rad, the swing leg leaving at theta_s' / 2 backwards."""
    w = 0.4 / float(time_scale(params))
    theta_n = float(np.arccos(np.cos(0.3) * float(params.l) / float(params.l + params.r0_eff)))
    return np.array([w, theta_n, 0.6 * w])


def coarse_starts(params, n: int = 7) -> np.ndarray:
    """An ``n^3`` grid of liftoff states over the ranges where gaits lie (docs/model.md, "Finding gaits")."""
    w = 1.0 / float(time_scale(params))
    lo = float(min_swing_angle(params))
    grid = np.meshgrid(
        np.linspace(0.05, 0.6, n) * w, lo + np.linspace(0.01, 0.35, n), np.linspace(-0.6, 0.6, n) * w, indexing="ij"
    )
    return np.stack([g.ravel() for g in grid], axis=1)


@dataclass
class Gait:
    """A walking gait of period ``period`` (0 when none was found): ``orbit`` holds its P
    liftoff states, ``fixed_point`` the one with the smallest theta_s'; per-step quantities
    are averaged over the period. ``status`` is ``"ok"`` or ``"no_gait"``."""

    status: str
    period: int = 0
    fixed_point: list = field(default_factory=list)
    orbit: list = field(default_factory=list)
    max_abs_eig: float = float("nan")
    eigenvalues: list = field(default_factory=list)
    speed: float = float("nan")
    mcot: float = float("nan")
    step_length: float = float("nan")
    step_time: float = float("nan")
    pushoff_class: str = ""
    residual: float = float("nan")
    search: str = ""

    def as_dict(self) -> dict:
        out = {
            "status": self.status,
            "period": self.period,
            "fixed_point": self.fixed_point,
            "max_abs_eig": self.max_abs_eig,
            "speed": self.speed,
            "mcot": self.mcot,
            "step_length": self.step_length,
            "step_time": self.step_time,
            "pushoff_class": self.pushoff_class,
            "eigenvalues": [[float(np.real(e)), float(np.imag(e))] for e in self.eigenvalues],
            "residual": self.residual,
            "search": self.search,
        }
        if self.period > 1:
            out["orbit"] = self.orbit
        return out


def describe(q, params, period: int, config: SolverConfig = DEFAULT_CONFIG, search: str = "") -> Gait:
    """Refine the period-P orbit through ``q`` by Newton and measure it. An orbit that is one of
    a shorter period (a slowly settling walk near a period doubling can pass the period-2 test
    first) is refined and reported with its own period."""
    fp = fixed_point(jnp.asarray(q, jnp.float64), params, period, config)
    if not bool(fp.converged):
        return Gait(status="no_gait", search=search + f"; Newton on G^{period} did not converge")
    # On the host: indexing and means of device arrays would each compile a program of their own.
    qs, infos = jax.tree_util.tree_map(np.asarray, simulate(fp.q, params, period, config))
    if period > 1 and np.max(np.abs(qs[period // 2] - qs[0])) <= 1e-7:
        return describe(fp.q, params, period // 2, config, search)
    orbit = qs[:period]
    first = int(np.argmin(orbit[:, 0]))
    classes = [PUSHOFF_CLASS_NAMES[int(c)] for c in infos.pushoff_class]
    classes = classes[first:] + classes[:first]
    return Gait(
        status="ok",
        period=period,
        fixed_point=orbit[first].tolist(),
        orbit=np.roll(orbit, -first, axis=0).tolist(),
        max_abs_eig=float(fp.max_abs_eig),
        eigenvalues=list(np.asarray(fp.eigenvalues)),
        speed=float(np.mean(infos.speed)),
        mcot=float(np.mean(infos.mcot)),
        step_length=float(np.mean(infos.step_length)),
        step_time=float(np.mean(infos.step_time)),
        pushoff_class=classes[0] if len(set(classes)) == 1 else "/".join(classes),
        residual=float(fp.residual),
        search=search,
    )


def find_gait(
    params, q0=None, n_steps: int = 150, grid: int = 7, tol: float = 1e-6, config: SolverConfig = DEFAULT_CONFIG
) -> Gait:
    """Find the walker's stable gait of period 1, 2, 4 or 8.

    Walk ``n_steps`` from ``q0`` (default ``default_start``); if the walk settles (to ``tol``)
    refine its orbit with Newton. Otherwise walk from each of ``grid^3`` coarse starts at once
    (one vmapped batch) and refine the first settled orbit of the shortest period. If no walk
    settles, Newton from the starts that kept walking finds period-1 fixed points; a stable one
    is returned, otherwise ``status = "no_gait"``.

    A walker with no energy put in (``energy_per_step`` 0) and no downhill slope has no gait, and
    none is searched: over a periodic step the heel strike's loss, positive for any step of
    nonzero length, must equal the work put in, so the only periodic motion is standing still
    (Newton can converge towards it: steps of 1 mm at 1 mm/s, |lambda| within 1e-5 of 1)."""
    if float(params.energy_per_step) <= 0 and float(params.slope) <= 0:
        return Gait(status="no_gait", search="nothing powers the walker (no energy put in, no downhill slope)")
    q0 = default_start(params) if q0 is None else np.asarray(q0, np.float64)
    qs, infos = jax.tree_util.tree_map(np.asarray, simulate(jnp.asarray(q0), params, n_steps, config))
    if int(infos.status[-1]) == Status.OK and (period := settled_period(qs, tol)):
        return describe(qs[-1], params, period, config, search="settled from the start state")

    starts = coarse_starts(params, grid)
    # Walks that stop at their first failure or once settled (the batch ends when every walk
    # has); the last 17 states decide the period, the first steps' statuses who walked.
    walks, winfos, last = _walks_batch(jnp.asarray(starts), params, n_steps, config, tol)
    walks, last = np.asarray(walks), np.asarray(last)
    periods = np.array([settled_period(w, tol) if s == Status.OK else 0 for w, s in zip(walks, last)])
    for period in PERIODS:
        hits = np.nonzero(periods == period)[0]
        if len(hits):
            gait = describe(
                walks[hits[0], -1],
                params,
                period,
                config,
                search=f"settled from {len(hits)} of {len(starts)} coarse starts",
            )
            if gait.status == "ok":
                return gait

    walked = np.all(np.asarray(winfos.status[:, :3]) == Status.OK, axis=1)  # rows after a failure stay zero
    if not walked.any():
        return Gait(status="no_gait", search="no coarse start walked three steps")
    # Newton from the starts that walked, in fixed blocks (one compiled shape for any count),
    # until a block gives a stable fixed point.
    unstable = 0
    for rows, rows_padded in blocks(np.flatnonzero(walked), NEWTON_BLOCK):
        fps = _fixed_points_batch(jnp.asarray(starts[rows_padded]), params, 1, config)
        converged = np.asarray(fps.converged)[: len(rows)]
        good = converged & (np.asarray(fps.max_abs_eig)[: len(rows)] < 1)
        if good.any():
            q = np.asarray(fps.q)[np.argmax(good)]
            return describe(q, params, 1, config, search="Newton from coarse starts")
        unstable += int(np.sum(converged))
    return Gait(status="no_gait", search=f"no walk settled; Newton found {unstable} unstable period-1 fixed points")
