"""Gradient-based design of the walker: the best gait for a cost or speed constraint.

Two problems over a subset ``vary`` of the ``Params`` fields, theta, within box bounds
``lo <= theta <= hi``, at the period-P gait ``q*(theta)`` (``sensitivity.gait_metrics``):

    objective "speed":  maximise V(theta)     subject to  mCoT(theta) <= c,
    objective "mcot":   minimise mCoT(theta)  subject to  V(theta) >= v,

both also subject to ``lambda_max(theta) <= 1 - margin`` (a stability margin). V is the
gait's speed [m/s], mCoT its mechanical cost of transport (dimensionless), lambda_max the
largest modulus of the eigenvalues of the return map's Jacobian at q*.

Method (every piece documented where it is implemented):

- **Scaling and bounds** (``_to_unit``): theta = lo + (hi - lo) u with u in [0, 1]^n; the
  optimiser works on u and projects onto the box by clipping. Objective and constraints are
  dimensionless: f = -V / V_0 or mCoT / mCoT_0 (V_0, mCoT_0 at the start), g_1 = mCoT / c - 1
  or 1 - V / v, g_2 = lambda_max - (1 - margin); feasible means g <= 0.
- **Constraints** by the augmented Lagrangian (Powell-Hestenes-Rockafellar, ``_lagrangian``)

      L_rho(u; mu) = f(u) + 1/(2 rho) sum_j [max(0, mu_j + rho g_j(u))^2 - mu_j^2],

  minimised over u for fixed multipliers mu >= 0 and weight rho; then
  ``mu <- max(0, mu + rho g)`` and, unless the largest violation max(0, g) fell to a quarter
  of the last one, ``rho <- rho_growth rho`` (up to ``rho_max``). At a minimiser of L_rho,
  ``mu_hat = max(0, mu + rho g)`` are the Lagrange multipliers of the KKT conditions.
- **Steps** by Rprop (``optax.scale_by_rprop``) on the projected gradient of L_rho: each
  coordinate moves by its own step size, grown x1.2 while its gradient keeps its sign and
  halved when it flips. The gradient's magnitude is never used, only its sign, which suits a
  handful of coordinates whose derivatives jump at event boundaries, and the step sizes give
  the convergence test: L_rho is minimised once every step size is below ``xtol`` (or the
  coordinate sits on a bound it is pushed against).
- **Walking region and warm starts**: every trial point solves for q* by Newton
  (``gait_metrics``) from the last accepted point's q* moved along the tangent
  ``dq*/dtheta`` (a first-order continuation predictor: basins are small). A trial walks
  when Newton converged, every step of the orbit walks, lambda_max < 1 and all derivatives
  are finite. A trial that does not is backtracked from the last good point: first retried
  with one of the moving coordinates held at its value, each in turn from the largest move
  (so that a step can slide along the region's edge when only some coordinates lead out of
  it), then with the whole step scaled by a trust factor in (0, 1], halved each round; the
  factor doubles again (up to 1) with each accepted step. When the step it allows is below
  ``xtol`` the point is at the edge of the walking region (to ``xtol``): L_rho is then
  minimised within the region, and the outer iteration goes on as below (trust reset to 1).
- **Gradients** by the implicit function theorem: ``gait_metrics`` differentiated in forward
  mode (``jax.jacfwd``) with respect to theta, for V, mCoT, lambda_max and q*.
- **Stopping**, each time L_rho is minimised (stationary to ``xtol``, or at the region's
  edge): a KKT point (g <= feas_tol and ``mu_hat_j |g_j| <= feas_tol``) is CONVERGED, or
  NOT_SMOOTH where ``gait_metrics`` flags the gait as not smooth in theta (its gradient is
  then one-sided), or LEFT_WALKING_REGION at the edge (the optimum within the region lies on
  its boundary, where the gait fails or turns unstable); a violation left at rho = rho_max
  is INFEASIBLE (no gait the optimiser reaches from its start meets the constraint);
  otherwise the multipliers are updated and Rprop restarts with step size
  ``restart_step``. A problem also stops when its budget (``max_evals``, ``max_outer``) is
  spent; it is then INFEASIBLE if a constraint is violated.

Batched design. Many problems (start points, constraint values, bounds) run in lockstep:
each iteration is *one* vmapped, jitted evaluation of ``gait_metrics`` and its derivatives
over all problems (``evaluate``), and the optimiser's arithmetic is batched numpy. Vmapping
the whole optimiser loop instead would put every problem's Newton solves and backtracking in
one program and make each problem wait for the slowest; the loop here is in Python, so a
problem that has finished or failed is not solved again (its slot in the batch repeats a
running problem's evaluation, whose result is discarded: a failing orbit can be much slower
than a walking one). The compiled evaluation depends on the batch size, ``vary``, ``period``,
``config`` and the Newton settings: keep these fixed across calls to reuse it. Measured on 2
busy CPU cores (vary = trig): 60 s to trace and compile for B = 1 (an unbatched program),
84 s for B = 3; then 10-50 ms per problem and evaluation.

Outcome per problem: ``OptStatus``; the optimum is the last accepted point.
"""

import dataclasses
import enum
from collections.abc import Sequence
from typing import TYPE_CHECKING

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..hybrid.poincare import DEFAULT_CONFIG
from ..hybrid.programs import saved
from ..hybrid.solver import SolverConfig
from ..model.params import PARAMETER_FIELDS, Params
from ..model.status import Status
from .sensitivity import SMOOTHNESS_NAMES, GaitMetrics, gait_metrics

if TYPE_CHECKING:  # optax is imported where the optimiser runs: other commands need not load it
    import optax

OBJECTIVES = ("speed", "mcot")

DEFAULT_BOUNDS = {"trig": (-0.6, 0.3), "r0": (0.0, 0.16), "k": (20.0, 500.0)}
"""Box bounds of the commonly varied fields [rad, m, N/m]: trig and r0 span the atlas of the
paper's Fig. 3 (walking gaits lie inside, for k = 100 N/m)."""


class OptStatus(enum.IntEnum):
    """How an optimisation ended (``Optimum.status``)."""

    CONVERGED = 0  # L_rho minimised, constraints met (to feas_tol), KKT point, smooth there
    INFEASIBLE = 1  # ended with a constraint violated: no gait reached meets it
    NO_GAIT = 2  # no stable period-P gait at the start (Newton failed or lambda_max >= 1)
    LEFT_WALKING_REGION = 3  # a KKT point of L_rho within the region, on its edge: steps out fail
    NOT_SMOOTH = 4  # converged where the gait is not smooth in theta (gait_metrics.smooth False)
    MAX_EVALS = 5  # feasible, the budget (max_evals or max_outer) ran out before convergence


OPT_STATUS_NAMES = tuple(s.name.lower() for s in OptStatus)
_RUNNING = -1


@dataclasses.dataclass(frozen=True)
class OptimiseSettings:
    """Optimiser settings; lengths and step sizes are in the unit box u (see module).

    step: Rprop's initial step size (0.02: 0.018 rad of trig in the default bounds).
    max_step: Rprop's largest step size (basins are small: the warm start needs short steps).
    xtol: L_rho is minimised when every step size is below it (1e-4: 9e-5 rad of trig).
    restart_step: step size after a multiplier update.
    feas_tol: largest constraint value accepted as feasible (relative for g_1: mCoT within
        1e-3 c of c; absolute for g_2). Not much below what xtol resolves: against the flight
        boundary an xtol of r0 changes mCoT by ~2e-4 of itself.
    rho, rho_growth, rho_max: the augmented Lagrangian's initial weight, its growth factor
        when the violation did not fall to a quarter, and its largest value; a violation left
        when rho = rho_max and L_rho is minimised ends the problem as infeasible. Keep rho
        moderate: a stiff penalty makes a narrow valley along an active constraint, where
        sign-based steps stall (over (trig, r0, k) with V >= 1 m/s from p2, rho = 1e4 stopped
        at mCoT 0.0656, rho = 10 reached 0.0511).
    max_outer: most multiplier updates.
    max_evals: evaluations of the gait and its gradient per problem (the start included).
    """

    step: float = 0.02
    max_step: float = 0.05
    xtol: float = 1e-4
    restart_step: float = 2e-3
    feas_tol: float = 1e-3
    rho: float = 10.0
    rho_growth: float = 10.0
    rho_max: float = 1e5
    max_outer: int = 30
    max_evals: int = 300


class Evaluation(eqx.Module):
    """``gait_metrics`` at a batch of points with the derivatives the optimiser uses.

    metrics: ``GaitMetrics`` (batched (B,)); d_speed, d_mcot, d_max_abs_eig: their gradients
    with respect to theta, (B, n) [per unit of each field]; d_q: dq*/dtheta, (B, 3, n)."""

    metrics: GaitMetrics
    d_speed: jax.Array
    d_mcot: jax.Array
    d_max_abs_eig: jax.Array
    d_q: jax.Array


class Optimum(eqx.Module):
    """Result of ``optimise`` per problem (batched (B,), numpy arrays).

    params: the optimum (the last accepted point; the start where there was no gait).
    theta: its values of the ``vary`` fields, (B, n).
    metrics: ``GaitMetrics`` there (for NO_GAIT: of the failed start, its flags say why).
    status: ``OptStatus`` code.
    evaluations: evaluations of the gait and its gradient used (each a Newton solve for q*
        and forward-mode derivatives of the map: "map-gradient evaluations").
    steps: accepted steps.
    constraints: (B, 2) [g_1, g_2] at the optimum (see module; <= feas_tol is feasible;
        inf for NO_GAIT).
    multipliers: (B, 2) the Lagrange multiplier estimates ``max(0, mu + rho g)``.
    kkt: the infinity norm of the projected gradient of the Lagrangian f + multipliers.g in
        the unit box: the stationarity residual at the optimum (inf for NO_GAIT). Small at a
        smooth optimum; of order curvature x xtol where the optimum is located only to xtol
        against a steep constraint (lambda_max rises steeply towards the flight boundary),
        and there the multipliers are estimates from one side.
    vary: the field names (static).
    """

    params: Params
    theta: np.ndarray
    metrics: GaitMetrics
    status: np.ndarray
    evaluations: np.ndarray
    steps: np.ndarray
    constraints: np.ndarray
    multipliers: np.ndarray
    kkt: np.ndarray
    vary: tuple = eqx.field(static=True)

    def as_dicts(self) -> list[dict]:
        """One plain dict per problem (JSON-ready; inf and NaN become None)."""

        def number(x):
            return float(x) if np.isfinite(x) else None

        m = self.metrics
        return [
            {
                "status": OPT_STATUS_NAMES[self.status[i]],
                "evaluations": int(self.evaluations[i]),
                "steps": int(self.steps[i]),
                "optimum": {n: float(self.theta[i, j]) for j, n in enumerate(self.vary)},
                "speed": number(m.speed[i]),
                "mcot": number(m.mcot[i]),
                "max_abs_eig": number(m.max_abs_eig[i]),
                "step_length": number(m.step_length[i]),
                "step_time": number(m.step_time[i]),
                "fixed_point": [float(x) for x in m.q[i]],
                "smoothness": SMOOTHNESS_NAMES[int(m.reason[i])],
                "constraints": [number(x) for x in self.constraints[i]],
                "multipliers": [float(x) for x in self.multipliers[i]],
                "kkt": number(self.kkt[i]),
            }
            for i in range(len(self.status))
        ]


def _with_values(params, names, theta):
    """``params`` with the fields ``names`` set to ``theta[..., i]`` (no range check)."""
    return eqx.tree_at(
        lambda p: tuple(getattr(p, n) for n in names), params, tuple(theta[..., i] for i in range(len(names)))
    )


def _evaluate_one(theta, q_guess, params, names, period, config, tol, max_iter):
    def f(theta):
        m = gait_metrics(_with_values(params, names, theta), q_guess, period, config, tol, max_iter)
        return (m.speed, m.mcot, m.max_abs_eig, m.q), m

    (d_speed, d_mcot, d_eig, d_q), m = jax.jacfwd(f, has_aux=True)(theta)
    return Evaluation(m, d_speed, d_mcot, d_eig, d_q)


_evaluate_unbatched = saved(eqx.filter_jit(_evaluate_one))


@saved
@eqx.filter_jit
def _evaluate_batch(theta, q_guess, params, *static):
    return jax.vmap(lambda t, q, p: _evaluate_one(t, q, p, *static))(theta, q_guess, params)


def evaluate(
    params: Params,
    theta,
    q_guess,
    vary: Sequence[str],
    period: int = 1,
    config: SolverConfig = DEFAULT_CONFIG,
    tol: float = 1e-9,
    max_iter: int = 30,
) -> Evaluation:
    """The gaits at ``params`` with the fields ``vary`` set to ``theta`` and the gradients of
    their speed, mCoT, lambda_max and fixed point with respect to theta.

    Args:
        params: a batch of walkers, ``params.shape == (B,)``.
        theta: (B, n) values of the fields ``vary`` [their units].
        q_guess: (B, 3) Newton's starts.
        vary, period, config, tol, max_iter: static (one compilation per setting and B).

    One jitted program: ``jax.vmap`` over the batch of ``jax.jacfwd`` of ``gait_metrics``
    (the implicit function theorem, ``sensitivity``); for B = 1 the unbatched program, which
    compiles about a third faster. The result is numpy."""
    _check_vary(vary)
    theta, q_guess = jnp.asarray(theta, jnp.float64), jnp.asarray(q_guess, jnp.float64)
    static = (tuple(vary), period, config, tol, max_iter)
    if params.shape == (1,):
        ev = jax.tree_util.tree_map(lambda x: x[None], _evaluate_unbatched(theta[0], q_guess[0], params[0], *static))
    else:
        ev = _evaluate_batch(theta, q_guess, params, *static)
    return jax.tree_util.tree_map(np.asarray, ev)


def _check_vary(vary):
    bad = [n for n in vary if n not in PARAMETER_FIELDS]
    if not vary or bad or len(set(vary)) != len(vary):
        raise ValueError(f"vary must name distinct Params fields {PARAMETER_FIELDS}, got {tuple(vary)}")


def walks(ev: Evaluation) -> np.ndarray:
    """Which points of an evaluation are in the walking region: Newton converged, every step
    of the orbit walks, the gait is stable (lambda_max < 1), and the values and derivatives
    the optimiser uses are finite."""
    m = ev.metrics
    numbers = (m.speed, m.mcot, m.max_abs_eig, m.q, ev.d_speed, ev.d_mcot, ev.d_max_abs_eig, ev.d_q)
    finite = np.all(np.isfinite(np.concatenate([np.reshape(x, (len(m.speed), -1)) for x in numbers], axis=1)), axis=1)
    return m.converged & (m.status == Status.OK) & (m.max_abs_eig < 1) & finite


def _to_unit(theta, lo, hi):
    """u = (theta - lo) / (hi - lo) in [0, 1]; 0 for a field fixed by lo == hi."""
    span = hi - lo
    return np.where(span > 0, (theta - lo) / np.where(span > 0, span, 1.0), 0.0)


def _constraints(ev, objective, bound, margin, refs):
    """The constraints (dimensionless, see module) and the theta-gradients of objective and
    constraints: ``g (B, 2), df (B, n), dg (B, 2, n)``. A bound of inf (speed) or 0 (mcot) means
    no g_1 (it is then -1 with zero gradient)."""
    m = ev.metrics
    has = np.isfinite(bound) & (bound > 0)
    b = np.where(has, bound, 1.0)[:, None]
    if objective == "speed":
        df = -ev.d_speed / refs[:, None]
        g1, dg1 = m.mcot / b[:, 0] - 1, ev.d_mcot / b
    else:
        df = ev.d_mcot / refs[:, None]
        g1, dg1 = 1 - m.speed / b[:, 0], -ev.d_speed / b
    g1, dg1 = np.where(has, g1, -1.0), np.where(has[:, None], dg1, 0.0)
    g = np.stack([g1, m.max_abs_eig - (1 - margin)], axis=1)
    return g, df, np.stack([dg1, ev.d_max_abs_eig], axis=1)


def _lagrangian(df, dg, g, mu, rho, span):
    """The gradient of L_rho in the unit box, ``span * (df + sum_j mu_hat_j dg_j)``, and the
    multiplier estimate ``mu_hat = max(0, mu + rho g)`` (the KKT multipliers at a minimiser
    of L_rho)."""
    mu_hat = np.maximum(0.0, mu + rho[:, None] * g)
    return span * (df + np.einsum("bj,bjn->bn", mu_hat, dg)), mu_hat


def _project(u, grad, span):
    """The projected gradient: zero for a fixed field and for a coordinate on a bound that the
    descent direction -grad points out of."""
    out = ((u <= 0) & (grad > 0)) | ((u >= 1) & (grad < 0)) | (span <= 0)
    return np.where(out, 0.0, grad)


def _select(mask, new, old):
    """Per problem (leading axis) ``new`` where mask else ``old``, over a pytree."""
    return jax.tree_util.tree_map(
        lambda a, b: np.where(np.reshape(mask, (-1,) + (1,) * (np.ndim(a) - 1)), a, b), new, old
    )


def optimise(
    start: Params,
    q_guess,
    objective: str,
    bound,
    vary: Sequence[str] = ("trig",),
    margin: float = 0.05,
    bounds: dict | None = None,
    period: int = 1,
    config: SolverConfig = DEFAULT_CONFIG,
    tol: float = 1e-9,
    max_iter: int = 30,
    settings: OptimiseSettings = OptimiseSettings(),
) -> Optimum:
    """Maximise speed subject to mCoT <= bound, or minimise mCoT subject to V >= bound, with
    lambda_max <= 1 - margin, over the fields ``vary`` within ``bounds``, for a batch of
    problems at once (module docstring: the method).

    Args:
        start: the start points, ``Params`` of shape (B,); the fields not in ``vary`` stay
            fixed. Broadcast with ``bound``: a shape-() start with B bounds runs B problems.
        q_guess: (B, 3) or (3,) Newton's start for the period-P fixed point at each start
            (e.g. from ``find_gait``; basins are small).
        objective: ``"speed"`` (bound = the mCoT cap c) or ``"mcot"`` (bound = the least
            speed v [m/s]); bound inf (speed) or 0 (mcot) for no such constraint. Scalar or
            (B,).
        vary: the ``Params`` fields to optimise, e.g. ``("trig",)`` or ``("trig", "r0", "k")``.
        margin: stability margin, lambda_max <= 1 - margin.
        bounds: ``{field: (lo, hi)}`` [units of the field], each scalar or (B,); default
            ``DEFAULT_BOUNDS``. lo == hi fixes the field for that problem.
        period, config, tol, max_iter: the gait (``gait_metrics``); static.
        settings: ``OptimiseSettings``.

    Returns:
        ``Optimum``, one entry per problem. A start without a stable gait ends as NO_GAIT
        after one evaluation; no problem raises or returns NaN parameters.

    Raises:
        ValueError: an unknown objective or field, a field without bounds, bounds outside
            the field's valid range or a start outside its bounds.
    """
    import optax

    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    _check_vary(vary)
    vary = tuple(vary)
    bounds = {**DEFAULT_BOUNDS, **(bounds or {})}
    if missing := [n for n in vary if n not in bounds]:
        raise ValueError(f"no bounds for {missing}: pass bounds={{name: (lo, hi)}}")
    if not 0 <= margin < 1:
        raise ValueError(f"margin must be in [0, 1), got {margin}")
    # Broadcast the problems to one batch of B.
    bound = np.asarray(bound, np.float64)
    batch = np.broadcast_shapes(
        start.shape, bound.shape, *(np.shape(bounds[n][0]) for n in vary), *(np.shape(bounds[n][1]) for n in vary)
    )
    if len(batch) > 1:
        raise ValueError(f"problems must form one batch (B,), got shape {batch}")
    size = batch[0] if batch else 1
    start = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (size,)), start)
    q = np.array(np.broadcast_to(np.asarray(q_guess, np.float64), (size, 3)))
    lo, hi = (
        np.stack([np.broadcast_to(np.asarray(bounds[n][side], np.float64), (size,)) for n in vary], axis=1)
        for side in (0, 1)
    )
    theta = np.stack([np.asarray(getattr(start, n)) for n in vary], axis=1)
    _check_bounds(start, vary, lo, hi, theta)

    def run(theta, q):
        return evaluate(start, theta, q, vary, period, config, tol, max_iter)

    ev = run(theta, q)
    status = np.where(walks(ev), _RUNNING, OptStatus.NO_GAIT)
    refs = np.where(status == _RUNNING, ev.metrics.speed if objective == "speed" else ev.metrics.mcot, 1.0)
    s = settings
    pb = _Problem(
        objective=objective,
        bound=np.broadcast_to(bound, (size,)),
        margin=margin,
        refs=np.where(refs > 0, refs, 1.0),
        lo=lo,
        span=hi - lo,
        settings=s,
        rprop=optax.scale_by_rprop(
            s.step, eta_minus=0.5, eta_plus=1.2, min_step_size=0.1 * s.xtol, max_step_size=s.max_step
        ),
        run=run,
    )
    u = _to_unit(theta, lo, hi)
    r = _Run(
        theta=theta,
        u=u,
        ev=ev,
        status=status,
        evaluations=np.ones(size, np.int64),
        steps=np.zeros(size, np.int64),
        state=jax.tree_util.tree_map(np.asarray, pb.rprop.init(u)),
        mu=np.zeros((size, 2)),
        rho=np.full(size, s.rho),
        violation=np.max(np.maximum(pb.constraints(ev)[0], 0.0), axis=1),
        outer=np.zeros(size, np.int64),
        trust=np.ones(size),
        edge=np.zeros(size, bool),
    )
    while np.any(r.status == _RUNNING):
        pg = _end_inner_solves(pb, r)
        if not np.any(r.status == _RUNNING):
            break
        step, new_state = _rprop_step(pb.rprop, pg, r.state)
        _backtrack(pb, r, step, new_state)
    g, df, dg = pb.constraints(r.ev)
    grad, mu_hat = _lagrangian(df, dg, g, r.mu, r.rho, pb.span)
    kkt = np.max(np.abs(_project(r.u, grad, pb.span)), axis=1)
    walked = r.status != OptStatus.NO_GAIT
    return Optimum(
        params=_with_values(start, vary, jnp.asarray(r.theta)),
        theta=r.theta,
        metrics=r.ev.metrics,
        status=r.status.astype(np.int32),
        evaluations=r.evaluations,
        steps=r.steps,
        constraints=np.where(walked[:, None], g, np.inf),
        multipliers=np.where(walked[:, None], mu_hat, 0.0),
        kkt=np.where(walked, kkt, np.inf),
        vary=vary,
    )


@dataclasses.dataclass(frozen=True)
class _Problem:
    """What stays fixed while a batch of B problems is optimised (arrays with leading axis B)."""

    objective: str
    bound: np.ndarray  # (B,) the constraint's bound: the mCoT cap or the least speed
    margin: float
    refs: np.ndarray  # (B,) the objective at the start, its scale
    lo: np.ndarray  # (B, n) lower bounds of theta
    span: np.ndarray  # (B, n) hi - lo
    settings: OptimiseSettings
    rprop: "optax.GradientTransformation"
    run: object  # (theta, q_guess) -> Evaluation

    def constraints(self, ev):
        """``_constraints`` of ``ev`` for these problems: ``g, df, dg``."""
        return _constraints(ev, self.objective, self.bound, self.margin, self.refs)


@dataclasses.dataclass
class _Run:
    """The optimiser's state per problem between iterations (numpy, leading axis B)."""

    theta: np.ndarray  # (B, n) the last accepted point
    u: np.ndarray  # (B, n) the same in the unit box
    ev: Evaluation  # at theta
    status: np.ndarray  # (B,) OptStatus, or _RUNNING
    evaluations: np.ndarray  # (B,) evaluations spent
    steps: np.ndarray  # (B,) accepted steps
    state: "optax.ScaleByRpropState"  # Rprop's step sizes and last steps, (B, n)
    mu: np.ndarray  # (B, 2) the multipliers
    rho: np.ndarray  # (B,) the penalty weight
    violation: np.ndarray  # (B,) the largest violation at the last multiplier update
    outer: np.ndarray  # (B,) multiplier updates so far
    trust: np.ndarray  # (B,) the backtracking's trust factor in (0, 1]
    edge: np.ndarray  # (B,) bool: at the edge of the walking region (to xtol)


def _end_inner_solves(pb: _Problem, r: _Run) -> np.ndarray:
    """Where L_rho is minimised (stationary to ``xtol``, or at the region's edge): stop at a KKT
    point, for infeasibility or a spent budget (module docstring, "Stopping"), else update the
    multipliers and restart Rprop; repeated until every running problem has a step to take, since
    an update needs no evaluation. Updates ``r``; returns the projected gradient of L_rho (B, n)."""
    import optax

    s = pb.settings
    g, df, dg = pb.constraints(r.ev)
    running = r.status == _RUNNING
    while True:
        grad, mu_hat = _lagrangian(df, dg, g, r.mu, r.rho, pb.span)
        pg = _project(r.u, grad, pb.span)
        inner_done = running & (r.edge | np.all((r.state.step_sizes < s.xtol) | (pg == 0), axis=1))
        if not np.any(inner_done):
            return pg
        feasible = np.max(g, axis=1) <= s.feas_tol
        complementary = np.all(mu_hat * np.abs(g) <= s.feas_tol, axis=1)
        kkt_point = inner_done & feasible & complementary
        interior = np.where(_is_smooth(r.ev, mu_hat), OptStatus.CONVERGED, OptStatus.NOT_SMOOTH)
        status = np.where(kkt_point, np.where(r.edge, OptStatus.LEFT_WALKING_REGION, interior), r.status)
        status = np.where(inner_done & ~kkt_point & ~feasible & (r.rho >= s.rho_max), OptStatus.INFEASIBLE, status)
        r.status = np.where(inner_done & (r.outer >= s.max_outer), _final(g, s, OptStatus.MAX_EVALS), status)
        update = inner_done & (r.status == _RUNNING)
        worst = np.max(np.maximum(g, 0.0), axis=1)
        r.rho = np.where(update & (worst > 0.25 * r.violation), np.minimum(r.rho * s.rho_growth, s.rho_max), r.rho)
        r.violation = np.where(update, worst, r.violation)
        r.mu = np.where(update[:, None], mu_hat, r.mu)
        r.outer = r.outer + update
        restart = optax.ScaleByRpropState(np.full_like(r.u, s.restart_step), np.zeros_like(r.u))
        r.state = _select(update, restart, r.state)
        r.trust = np.where(update, 1.0, r.trust)
        r.edge &= ~update
        running = r.status == _RUNNING


def _backtrack(pb: _Problem, r: _Run, step: np.ndarray, new_state) -> None:
    """Take the Rprop ``step`` (B, n) of every running problem, backtracking (module docstring) a
    trial that leaves the walking region: retried from the last good point with one moving
    coordinate held, in turn from the largest move (``hold`` counts the coordinates tried), then
    with the trust factor halved. Updates ``r``."""
    s = pb.settings
    size = len(r.status)
    moving = np.sum(step != 0, axis=1)
    order = np.argsort(-np.abs(step), axis=1)
    hold = np.zeros(size, np.int64)
    pending = r.status == _RUNNING
    while np.any(pending):
        keep = np.ones_like(step, dtype=bool)
        held = hold > 0
        keep[np.flatnonzero(held), order[held, hold[held] - 1]] = False
        u_trial = np.clip(r.u - r.trust[:, None] * step * keep, 0.0, 1.0)
        theta_trial = pb.lo + pb.span * u_trial
        # Newton's start: the current q* moved along its tangent dq*/dtheta.
        guess = r.ev.metrics.q + np.einsum("bin,bn->bi", r.ev.d_q, theta_trial - r.theta)
        # Problems not pending repeat a pending one's inputs; their results are dropped.
        index = np.where(pending, np.arange(size), np.argmax(pending))
        trial = pb.run(theta_trial[index], guess[index])
        r.evaluations = r.evaluations + pending
        ok = pending & walks(trial)
        r.ev = _select(ok, trial, r.ev)
        r.theta, r.u = np.where(ok[:, None], theta_trial, r.theta), np.where(ok[:, None], u_trial, r.u)
        # Rprop's state moves on for the coordinates that moved.
        moved = ok[:, None] & keep
        r.state = jax.tree_util.tree_map(lambda a, b: np.where(moved, a, b), new_state, r.state)
        r.steps = r.steps + ok
        failed = pending & ~ok
        hold = np.where(failed & (moving >= 2) & (hold < moving), hold + 1, 0)
        r.trust = np.where(ok, np.minimum(1.0, 2 * r.trust), np.where(failed & (hold == 0), 0.5 * r.trust, r.trust))
        pending = failed
        # At the edge: L_rho is minimised within the walking region (see "Stopping").
        r.edge |= pending & np.all(np.abs(r.u - np.clip(r.u - r.trust[:, None] * step, 0.0, 1.0)) < s.xtol, axis=1)
        spent = (r.status == _RUNNING) & (r.evaluations >= s.max_evals)
        r.status = np.where(spent, _final(pb.constraints(r.ev)[0], s, OptStatus.MAX_EVALS), r.status)
        pending &= (r.status == _RUNNING) & ~r.edge


def _rprop_step(rprop, pg, state):
    """The Rprop (iRprop-) step for the projected gradient ``pg``, (B, n), and the new state.

    The step is ``step_size * sign(pg)``, zero for a coordinate whose gradient just flipped
    sign (its step size halved). It is read from the new state's ``prev_updates``: optax
    0.2.9's ``scale_by_rprop`` returns the *previous* step as its update (optax pull request
    1725), while its state holds the current one. Where every coordinate flipped, the step
    Rprop takes next from the same gradient is used instead of a zero step."""
    state = jax.tree_util.tree_map(np.asarray, rprop.update(pg, state)[1])
    idle = np.all(state.prev_updates == 0, axis=1) & np.any(pg != 0, axis=1)
    again = jax.tree_util.tree_map(np.asarray, rprop.update(pg, state)[1])
    state = _select(idle, again, state)
    return state.prev_updates, state


def _final(g, s: OptimiseSettings, otherwise):
    """The status of a problem that stops without converging: INFEASIBLE where a constraint
    is violated, else ``otherwise``."""
    return np.where(np.max(g, axis=1) > s.feas_tol, OptStatus.INFEASIBLE, otherwise)


def _is_smooth(ev, mu_hat):
    """The gait is smooth in theta (``GaitMetrics.smooth``), and so is lambda_max where its
    constraint is active (``eig_smooth``)."""
    m = ev.metrics
    return m.smooth & (m.eig_smooth | (mu_hat[:, 1] == 0))


def _check_bounds(start, vary, lo, hi, theta):
    """Raise ValueError for bounds outside a field's valid range, lo > hi, or a start outside
    its bounds."""
    start.replace(**{n: lo[:, i] for i, n in enumerate(vary)})
    start.replace(**{n: hi[:, i] for i, n in enumerate(vary)})
    for i, n in enumerate(vary):
        if np.any(lo[:, i] > hi[:, i]):
            raise ValueError(f"bounds of {n}: lo > hi ({lo[:, i]} > {hi[:, i]})")
        if np.any((theta[:, i] < lo[:, i]) | (theta[:, i] > hi[:, i])):
            raise ValueError(f"start {n} = {theta[:, i]} outside its bounds [{lo[:, i]}, {hi[:, i]}]")
