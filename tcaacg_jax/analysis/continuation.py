"""Continuation of gaits: branches of period-P fixed points in one parameter, their
bifurcations, and branch switching at period doublings.

A period-P gait at the parameter value lambda is a zero of

    F(q, mu) = G^P(q; p(mu)) - q,      p(mu) = p_from + mu (p_to - p_from),   x = (q, mu) in R^4,

with ``mu`` in [0, 1] running along the straight line from ``p_from`` to ``p_to`` in parameter
space (one field for a branch: lambda = A + mu (B - A)). The solutions form curves in R^4.

**Pseudo-arclength continuation.** From a point x_k with unit tangent t_k (the null vector of
the 3 x 4 Jacobian ``DF = [D_qG^P - I, dG^P/dmu]``, by forward-mode autodiff through the map,
events included), the predictor is ``x_k + h t_k`` and Newton corrects it on

    F(x) = 0,    t_k . (x - x_k - h t_k) = 0        (4 equations, 4 unknowns),

so the branch is followed through folds (where it turns back in mu). The next tangent solves
``[DF; t_k] t = e_4`` (normalised), which keeps its orientation. The step h grows by 1.5 after a
correction in at most 3 Newton iterations and halves after a failed one, down to a floor.

**Test functions** on the branch, with ``A = D_qG^P`` (3 x 3, one eigenvalue structurally zero:
the swing leg's velocity is forgotten at every impact, so the live eigenvalues are the other
two, mu_1 and mu_2):

    fold (eigenvalue +1):                 psi_F  = det(A - I)      = -(mu_1 - 1)(mu_2 - 1)
    period doubling (eigenvalue -1):      psi_PD = det(A + I)      =  (mu_1 + 1)(mu_2 + 1)
    Neimark-Sacker (|mu_1,2| = 1, complex): psi_NS = det(adj(A) - I) = -(mu_1 mu_2 - 1)

``adj(A)`` has the eigenvalues mu_i mu_j (i < j) — for a 3 x 3 matrix it is the bialternate
product's analogue —, and the structural zero makes two of them zero, so psi_NS vanishes
exactly where mu_1 mu_2 = 1; it is an NS point when the pair is complex there (a real pair
with mu_1 mu_2 = 1 is a neutral saddle and is not reported). The non-smooth events of this
model are a change of the pushoff class (R1/R2/R3, any step of the orbit) and the failure
boundary where one step of the orbit starts to fail (its ``Status``). On a branch that came
from a period doubling, ``sigma = w . (G^{P/2}(q) - q)`` (w: the previous point's direction of
``G^{P/2}(q) - q``) changes sign where the branch merges back into the period-P/2 branch.

**Location.** Between two branch points with a sign change (or a class change, or a failure
after the last good point) the event is found on the arc ``s -> correct(x_k + s t_k)``, s in
[0, h]: by the Illinois (safeguarded false position) method on the test function, by
bisection for the non-smooth events, until the bracket is below ``ptol`` in mu (default 1e-11,
so 1e-11 (B - A) in the parameter).

**Branch switching.** At a period doubling with -1 eigenvector v of A, the period-2P branch
leaves the period-P one as a pitchfork of G^{2P}: its first point is the correction of
``(q* + h v, mu*)`` on the plane ``v . (q - q*) = h`` (which the period-P branch crosses far
away), and it is continued like any branch. Cascades 1 -> 2 -> 4 -> 8 are followed up to
``max_period``.

Everything is host-side Python driving two small jitted programs per period (the corrector and
nothing else), so one branch costs a few map-Jacobian evaluations per point.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..hybrid.blocks import lane_pool
from ..hybrid.poincare import DEFAULT_CONFIG, StepInfo
from ..hybrid.programs import saved
from ..hybrid.solver import SolverConfig
from ..model.params import PARAMETER_FIELDS
from ..model.status import PUSHOFF_CLASS_NAMES, STATUS_NAMES, Status
from .gait import orbit_steps

EVENT_TYPES = ("fold", "period_doubling", "neimark_sacker", "pushoff_class", "boundary", "merge")


def _fixed_mu_tangent():
    """The corrector's tangent of a natural-parameter step, e_4: mu held fixed."""
    return jnp.eye(4, dtype=jnp.float64)[3]


class Correction(eqx.Module):
    """A corrected point (batched under vmap).

    x: (q, mu), shape (4,); residual: ``max |G^P(q) - q|`` (inf where a step fails);
    converged: residual <= tol and every step walked; iterations: Newton steps;
    jacobian: ``DF`` (3 x 4); status: the first failing step's Status (OK when it walks);
    orbit: the P liftoff states q, G(q), ..., G^{P-1}(q), shape (P, 3);
    infos: the P steps' ``StepInfo`` (fields of shape (P,))."""

    x: jax.Array
    residual: jax.Array
    converged: jax.Array
    iterations: jax.Array
    jacobian: jax.Array
    status: jax.Array
    orbit: jax.Array
    infos: StepInfo


def params_at(p_from, p_to, mu):
    """``p_from + mu (p_to - p_from)``, field by field (fields equal in both stay exact)."""
    return jax.tree_util.tree_map(lambda a, b: a + mu * (b - a), p_from, p_to)


def _evaluate(x, p_from, p_to, period, config, mu_fixed=False, length=None):
    """F at x with ``DF`` (3 x 4; with ``mu_fixed`` only its q columns are computed, the mu
    column left zero: a natural-parameter step never uses it, and it costs a fifth of the
    forward-mode pass), the orbit's status, states, StepInfos and the residual's max norm
    (``length``: as ``orbit_steps``'s, for a traced period)."""

    def f(q, mu):
        q_p, status, states, infos = orbit_steps(q, params_at(p_from, p_to, mu), period, config, length)
        return q_p - q, (q_p - q, status, states, infos)

    if mu_fixed:
        jac_q, (res, status, states, infos) = jax.jacfwd(f, has_aux=True)(x[:3], x[3])
        jac = jnp.concatenate([jac_q, jnp.zeros((3, 1), jac_q.dtype)], axis=1)
    else:
        jac, (res, status, states, infos) = jax.jacfwd(lambda x: f(x[:3], x[3]), has_aux=True)(x)
    norm = jnp.where(status == Status.OK, jnp.max(jnp.abs(res)), jnp.inf)
    return res, jac, status, states, infos, norm


def _going(iterations, norm, status, best, max_iter, tol):
    """Whether Newton goes on: under ``max_iter`` iterations, the residual above ``tol``, every
    step walked, and no divergence (the residual tenfold its best so far)."""
    return (iterations < max_iter) & (norm > tol) & (status == Status.OK) & (norm < 10 * best)


def _newton_step(x, x_pred, res, jac, tangent):
    """x + dx with ``[DF; tangent] dx = -[F; tangent . (x - x_pred)]`` (a non-finite dx is not taken)."""
    system = jnp.concatenate([jac, tangent[None]], axis=0)
    rhs = -jnp.concatenate([res, (tangent @ (x - x_pred))[None]])
    dx = jnp.linalg.solve(system, rhs)
    return x + jnp.where(jnp.all(jnp.isfinite(dx)), dx, 0.0)


def correct(
    x_pred,
    tangent,
    p_from,
    p_to,
    period: int,
    config: SolverConfig = DEFAULT_CONFIG,
    tol: float = 1e-10,
    max_iter: int = 8,
) -> Correction:
    """Newton on ``[F(x); tangent . (x - x_pred)] = 0`` from ``x_pred`` (pseudo-arclength
    corrector; ``tangent = e_4`` fixes mu, natural-parameter Newton; ``tangent = None`` too, and
    ``jacobian``'s mu column is then not computed: zero). Pure, jit/vmap-able.

    Stops at residual <= tol, after ``max_iter`` iterations, when a step of the orbit fails,
    or when the residual grows tenfold (divergence)."""

    def cond(c):
        it, x, res, jac, status, states, infos, norm, best = c
        return _going(it, norm, status, best, max_iter, tol)

    mu_fixed = tangent is None
    tangent = _fixed_mu_tangent() if mu_fixed else tangent

    def body(c):
        it, x, res, jac, status, states, infos, norm, best = c
        x = _newton_step(x, x_pred, res, jac, tangent)
        return (it + 1, x) + _evaluate(x, p_from, p_to, period, config, mu_fixed) + (jnp.minimum(best, norm),)

    x_pred = jnp.asarray(x_pred, jnp.float64)
    start = (0, x_pred) + _evaluate(x_pred, p_from, p_to, period, config, mu_fixed)
    it, x, res, jac, status, states, infos, norm, _ = jax.lax.while_loop(cond, body, start + (start[-1],))
    return Correction(
        x=x,
        residual=norm,
        converged=(norm <= tol) & (status == Status.OK),
        iterations=it,
        jacobian=jac,
        status=status,
        orbit=states,
        infos=infos,
    )


_correct_jit = saved(eqx.filter_jit(correct))


def track(q, p_from, p_to, period: int, config: SolverConfig = DEFAULT_CONFIG, **settings):
    """Natural-parameter continuation of the period-P fixed point ``q`` of ``p_from`` to
    ``p_to`` (mu from 0 to 1): sub-steps of mu, each corrected by Newton at fixed mu
    (``correct`` with ``tangent=None``) from a secant predictor, doubled after a quick correction
    (at most ``quick`` iterations, where each correction stops: a slower one would be refused
    anyway) and halved after a failed one, down to ``min_step``, for at most ``max_tries``
    sub-steps (``settings``: the fields of ``_TrackMachine``, with their defaults there).
    Never one bare jump: the first sub-step is ``first_step``. Returns the ``Correction`` at
    mu = 1 (``converged`` False, and ``x[3]`` the last mu reached, where the branch could not
    be followed: a fold, a failure boundary or a non-smooth switch lies in between; its
    ``jacobian``'s mu column is not computed: zero). With ``record``, ``(correction,
    TrackRecord)``: what each sub-step tried (for profiling the sub-steps; the same correction).
    Pure, jit/vmap-able (``period`` and the settings static). One loop, one evaluation of F per
    iteration (``_TrackState``), so that under vmap no member waits for another's sub-step;
    ``track_queue`` also refills a finished member's lane."""
    machine = _TrackMachine(period, config, **settings)
    s = jax.lax.while_loop(lambda s: ~s.finished, lambda s: machine.tick(s, p_from, p_to), machine.start(q, p_from))
    return (machine.result(s), s.log) if machine.record else machine.result(s)


def track_queue(qs, p_from, p_to, n, period: int, config: SolverConfig = DEFAULT_CONFIG, lanes: int = 16, **settings):
    """``track`` of the first ``n`` orbits of ``qs`` (shape (N, 3); ``p_from``, ``p_to`` of batch
    shape (N,)), ``lanes`` at a time: a lane whose orbit has finished takes the next one of the
    queue at once, so that no lane waits for another (a vmapped ``track`` runs until its slowest
    member has finished, every lane with it). Returns the ``Correction`` of each orbit, batch
    shape (N,); rows from ``n`` on are zero. ``n`` may be traced: one program (N, ``lanes``,
    ``period`` and ``settings`` static) serves every queue length up to N; and ``period`` too,
    with ``length`` in ``settings`` (``_TrackMachine``)."""
    machine = _TrackMachine(period, config, **settings)
    return lane_pool(
        lambda row: machine.start(row[0], row[1]),
        lambda s, row: machine.tick(s, row[1], row[2]),
        lambda s: s.finished,
        machine.result,
        (qs, p_from, p_to),
        n,
        lanes,
    )


class _TrackState(eqx.Module):
    """One orbit's tracking between two evaluations of F (batched under vmap).

    The sub-steps closed: ``mu`` reached, with the orbit point ``q`` there, ``mu_prev`` and
    ``q_prev`` the sub-step before (the secant predictor), ``dmu`` the next sub-step, ``tries``
    sub-steps made. The correction in progress: ``target`` its mu, ``x_pred`` its predictor,
    ``current`` its last iterate (a ``Correction``), ``res`` F there, ``best`` the smallest
    residual before it, ``going`` whether Newton goes on from it (else the next sub-step starts).
    ``last``: the correction at mu = 1 once arrived; ``finished``: arrived, or given up."""

    mu: jax.Array
    q: jax.Array
    mu_prev: jax.Array
    q_prev: jax.Array
    dmu: jax.Array
    tries: jax.Array
    target: jax.Array
    x_pred: jax.Array
    current: Correction
    res: jax.Array
    best: jax.Array
    going: jax.Array
    last: Correction
    finished: jax.Array
    log: TrackRecord | None


@dataclass(frozen=True)
class _TrackMachine:
    """``track``'s sub-steps as a state machine, one evaluation of F per ``tick``.

    ``tol``: the residual ``max |G^P(q) - q|`` a correction must reach. 1e-9, as the attractor
    search's polish: at the map's default tolerances (rtol 1e-11) a 1e-10 target sits near the
    floor the residual's rounding and step-size noise allow, so corrections stalled there until
    ``quick`` ran out (on the 41 x 23 atlas's period-1 tracking: 561 of 769 orbits arrived at
    1e-10 in twice the evaluations; 624 at 1e-9, the same 561 among them, within 1.3e-9)."""

    period: int
    config: SolverConfig = DEFAULT_CONFIG
    length: int | None = None  # given: ``period`` may be traced, the orbits' rows this many
    tol: float = 1e-9
    quick: int = 5
    first_step: float = 0.5
    min_step: float = 1 / 256
    max_tries: int = 24
    record: bool = False

    def start(self, q, p_from) -> _TrackState:
        blank = jax.tree_util.tree_map(
            lambda sd: jnp.zeros(sd.shape, sd.dtype),
            jax.eval_shape(
                lambda: correct(jnp.zeros(4), None, p_from, p_from, self.length or self.period, self.config, self.tol)
            ),
        )
        zero, q = jnp.zeros((), jnp.float64), jnp.asarray(q, jnp.float64)
        log = None
        if self.record:
            n = self.max_tries
            log = TrackRecord(jnp.zeros(n), jnp.zeros(n, bool), jnp.zeros(n, int))
        false = jnp.asarray(False)
        return _TrackState(
            zero, q, zero, q, jnp.asarray(self.first_step, jnp.float64), jnp.asarray(0), zero, jnp.zeros(4),
            blank, jnp.zeros(3), zero, false, blank, false, log,
        )  # fmt: skip

    def tick(self, s: _TrackState, p_from, p_to) -> _TrackState:
        """The next iterate of the correction going (``correct``'s Newton step), else the next
        sub-step's predictor, evaluated; where the correction stops there, its sub-step closes."""
        target = jnp.where(s.going, s.target, jnp.minimum(s.mu + s.dmu, 1.0))
        secant = (s.q - s.q_prev) / jnp.where(s.mu > s.mu_prev, s.mu - s.mu_prev, 1.0)
        pred = jnp.concatenate([jnp.where(s.mu > s.mu_prev, s.q + secant * (target - s.mu), s.q), target[None]])
        x_pred = jnp.where(s.going, s.x_pred, pred)
        x = jnp.where(
            s.going, _newton_step(s.current.x, s.x_pred, s.res, s.current.jacobian, _fixed_mu_tangent()), pred
        )
        res, jac, status, states, infos, norm = _evaluate(
            x, p_from, p_to, self.period, self.config, mu_fixed=True, length=self.length
        )
        iterations = jnp.where(s.going, s.current.iterations + 1, 0)
        best = jnp.where(s.going, jnp.minimum(s.best, s.current.residual), norm)
        converged = (norm <= self.tol) & (status == Status.OK)
        current = Correction(x, norm, converged, iterations, jac, status, states, infos)
        going = _going(iterations, norm, status, best, self.quick, self.tol)

        # The sub-step closes where its correction stopped: accepted if it converged (in at
        # most ``quick`` iterations), and the next one doubled, else halved.
        ok = converged
        arrived = ok & (target >= 1.0)
        dmu = jnp.where(ok, 2 * s.dmu, s.dmu / 2)
        log = s.log
        if self.record:
            log = TrackRecord(
                target=log.target.at[s.tries].set(target),
                converged=log.converged.at[s.tries].set(ok),
                iterations=log.iterations.at[s.tries].set(iterations),
            )
        closed = (
            jnp.where(ok, target, s.mu),
            jnp.where(ok, x[:3], s.q),
            jnp.where(ok, s.mu, s.mu_prev),
            jnp.where(ok, s.q, s.q_prev),
            dmu,
            s.tries + 1,
            jax.tree_util.tree_map(lambda a, b: jnp.where(arrived, a, b), current, s.last),
            arrived | (dmu < self.min_step) | (s.tries + 1 >= self.max_tries),
            log,
        )
        kept = (s.mu, s.q, s.mu_prev, s.q_prev, s.dmu, s.tries, s.last, s.finished, s.log)
        mu, q, mu_prev, q_prev, dmu, tries, last, finished, log = jax.tree_util.tree_map(
            lambda a, b: jnp.where(going, b, a), closed, kept
        )
        return _TrackState(
            mu, q, mu_prev, q_prev, dmu, tries, target, x_pred, current, res, best, going, last, finished, log
        )

    def result(self, s: _TrackState) -> Correction:
        """The correction at mu = 1 where the orbit arrived, else with ``x = (q, mu reached)``."""
        return eqx.tree_at(
            lambda c: c.x, s.last, jnp.where(s.last.converged, s.last.x, jnp.concatenate([s.q, s.mu[None]]))
        )


class TrackRecord(eqx.Module):
    """The sub-steps of one ``track`` (batched under vmap), shape (max_tries,), rows past the
    last sub-step zero: ``target`` the mu each tried, ``converged`` whether its correction did
    (within ``quick`` iterations), ``iterations`` its Newton iterations."""

    target: jax.Array
    converged: jax.Array
    iterations: jax.Array


def tangent_at(jacobian, previous) -> np.ndarray:
    """The unit null vector of the 3 x 4 ``jacobian`` with ``t . previous > 0``."""
    system = np.vstack([np.asarray(jacobian), np.asarray(previous)])
    t = np.linalg.solve(system, np.array([0.0, 0.0, 0.0, 1.0]))
    return t / np.linalg.norm(t)


def adjugate(a: np.ndarray) -> np.ndarray:
    """The adjugate of a 3 x 3 matrix (transposed cofactors; defined for singular ``a``)."""
    cof = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            minor = np.delete(np.delete(a, i, axis=0), j, axis=1)
            cof[i, j] = (-1) ** (i + j) * np.linalg.det(minor)
    return cof.T


def test_functions(jacobian) -> dict:
    """``psi_F, psi_PD, psi_NS`` (module docstring) from ``DF`` (3 x 4)."""
    a = np.asarray(jacobian)[:, :3] + np.eye(3)
    return {
        "fold": float(np.linalg.det(a - np.eye(3))),
        "period_doubling": float(np.linalg.det(a + np.eye(3))),
        "neimark_sacker": float(np.linalg.det(adjugate(a) - np.eye(3))),
    }


@dataclass
class BranchPoint:
    """One point of a branch: the parameter ``value``, the period-P fixed point ``q`` (the
    continued orbit point), the eigenvalues of DG^P, the orbit's averages and classes."""

    value: float
    mu: float
    q: np.ndarray
    period: int
    eigenvalues: np.ndarray
    speed: float
    mcot: float
    pushoff_class: tuple
    jacobian: np.ndarray = field(repr=False)
    orbit: np.ndarray = field(repr=False)

    @property
    def max_abs_eig(self) -> float:
        return float(np.max(np.abs(self.eigenvalues)))

    @property
    def stable(self) -> bool:
        return self.max_abs_eig < 1

    def as_dict(self) -> dict:
        return {
            "value": self.value,
            "fixed_point": [float(v) for v in self.q],
            "period": self.period,
            "eigenvalues": [[float(e.real), float(e.imag)] for e in self.eigenvalues],
            "max_abs_eig": self.max_abs_eig,
            "stable": self.stable,
            "speed": self.speed,
            "mcot": self.mcot,
            "pushoff_class": "/".join(PUSHOFF_CLASS_NAMES[c] for c in self.pushoff_class),
        }


@dataclass
class Event:
    """A located event: ``type`` (``EVENT_TYPES``), the parameter ``value``, the branch
    ``point`` there and a ``detail`` line."""

    type: str
    value: float
    point: BranchPoint | None
    detail: str
    branch: int = 0

    def __post_init__(self):
        if self.type not in EVENT_TYPES:
            raise ValueError(f"event type must be one of {EVENT_TYPES}, got {self.type!r}")

    def as_dict(self) -> dict:
        return {
            "type": self.type,
            "value": self.value,
            "fixed_point": None if self.point is None else [float(v) for v in self.point.q],
            "eigenvalues": None
            if self.point is None
            else [[float(e.real), float(e.imag)] for e in self.point.eigenvalues],
            "period": None if self.point is None else self.point.period,
            "branch": self.branch,
            "detail": self.detail,
        }


@dataclass
class Branch:
    """A followed branch of period-``period`` gaits; ``end`` says why it stopped
    (``reason``: ``range_end``, ``boundary``, ``merge``, ``not_smooth``, ``max_points``,
    ``closed``, ``no_start``; ``value``; ``detail``); ``parent``: the index of the branch it
    was switched from (None for the first), at the period doubling at ``origin``."""

    period: int
    points: list
    events: list
    end: dict
    parent: int | None = None
    origin: float | None = None

    def values(self) -> np.ndarray:
        return np.array([pt.value for pt in self.points])


@dataclass
class Continuation:
    """The result of ``continue_branch``: every branch followed, in order of discovery."""

    parameter: str
    start: float
    stop: float
    branches: list

    @property
    def events(self) -> list:
        return [e for b in self.branches for e in b.events]

    def as_dict(self) -> dict:
        return {
            "parameter": self.parameter,
            "from": self.start,
            "to": self.stop,
            "branch": [dict(pt.as_dict(), branch=i) for i, b in enumerate(self.branches) for pt in b.points],
            "events": [e.as_dict() for e in self.events],
            "end": self.branches[0].end if self.branches else {"reason": "no_start"},
            "branches": [
                {
                    "index": i,
                    "period": b.period,
                    "parent": b.parent,
                    "origin": b.origin,
                    "points": len(b.points),
                    "end": b.end,
                }
                for i, b in enumerate(self.branches)
            ],
        }


@dataclass(frozen=True)
class ContinuationSettings:
    """Step control and tolerances of ``continue_branch`` (mu is the fraction of the range).

    h0, h_min, h_max: first, smallest and largest step (arclength in (q, mu));
    grow: factor after a quick correction (<= ``quick`` Newton iterations); tol: Newton
    residual (times P for period P); max_iter: Newton iterations per correction; ptol: event location in mu;
    max_turn: smallest cosine between successive tangents (a sharper turn is refused: the
    step may have jumped to another branch); max_points: per branch; max_period: deepest
    period of a cascade followed by branch switching; switch_h: first step of a switched
    branch along the -1 eigenvector."""

    h0: float = 0.02
    h_min: float = 1e-6
    h_max: float = 0.05
    grow: float = 1.5
    quick: int = 3
    tol: float = 1e-10
    max_iter: int = 8
    ptol: float = 1e-11
    max_turn: float = 0.9
    max_points: int = 2000
    max_period: int = 8
    switch_h: float = 2e-3


class _Tracer:
    """Follows branches between ``p_from`` (mu = 0) and ``p_to`` (mu = 1)."""

    def __init__(self, field_name, start, stop, base, config, settings):
        self.field = field_name
        self.start, self.stop = float(start), float(stop)
        self.p_from = base.replace(**{field_name: self.start})
        self.p_to = base.replace(**{field_name: self.stop})
        self.config, self.s = config, settings

    def value(self, mu) -> float:
        return self.start + float(mu) * (self.stop - self.start)

    def correct(self, x_pred, tangent, period) -> Correction:
        # The residual's floor (the solver's error) grows with the number of steps in G^P.
        out = _correct_jit(
            jnp.asarray(x_pred),
            jnp.asarray(tangent, jnp.float64),
            self.p_from,
            self.p_to,
            period,
            self.config,
            self.s.tol * period,
            self.s.max_iter,
        )
        return jax.tree_util.tree_map(np.asarray, out)

    def point(self, c: Correction, period) -> BranchPoint:
        a = c.jacobian[:, :3] + np.eye(3)
        return BranchPoint(
            value=self.value(c.x[3]),
            mu=float(c.x[3]),
            q=c.x[:3].copy(),
            period=period,
            eigenvalues=np.linalg.eigvals(a),
            speed=float(np.mean(c.infos.speed)),
            mcot=float(np.mean(c.infos.mcot)),
            pushoff_class=tuple(int(k) for k in c.infos.pushoff_class),
            jacobian=c.jacobian,
            orbit=c.orbit,
        )

    def as_period(self, pt: BranchPoint, period) -> BranchPoint:
        """The orbit of ``pt`` seen as one of ``period`` (a multiple of its own): G^period, its
        Jacobian and the orbit's steps, from one correction at ``pt``'s parameter."""
        c = self.correct(np.concatenate([pt.q, [pt.mu]]), np.eye(4)[3], period)
        return self.point(c, period)

    # -- event location on the arc s -> correct(x + s t) ------------------------------------

    def _on_arc(self, x, t, s, period):
        c = self.correct(x + s * t, t, period)
        return c if bool(c.converged) else None

    def _locate_root(self, x, t, h, period, fn, f0, f1):
        """Illinois on ``fn(correction)`` over s in [0, h] (f0, f1 its values at the ends)."""
        a, b, fa, fb, side, best = 0.0, h, f0, f1, 0, None
        for _ in range(80):
            s = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
            if not (min(a, b) < s < max(a, b)):
                s = 0.5 * (a + b)
            c = self._on_arc(x, t, s, period)
            if c is None:  # the arc failed inside the bracket: bisect instead
                s = 0.5 * (a + b)
                c = self._on_arc(x, t, s, period)
                if c is None:
                    return best
            fs, best = fn(c), c
            if np.sign(fs) == np.sign(fb):
                b, fb = s, fs
                if side == -1:
                    fa *= 0.5
                side = -1
            else:
                a, fa = b, fb
                b, fb = s, fs
                if side == 1:
                    fa *= 0.5
                side = 1
            if abs(b - a) * abs(t[3]) <= self.s.ptol or fs == 0:
                return best
        return best

    def _bisect(self, x, t, h, period, same):
        """The last corrected point on the arc before ``same(correction)`` turns False (or the
        correction fails): bisection over s in [0, h]; returns (good, bad-or-None)."""
        a, b, good, bad = 0.0, h, None, None
        for _ in range(80):
            if abs(b - a) * max(abs(t[3]), 1e-3) <= self.s.ptol:
                break
            s = 0.5 * (a + b)
            c = self.correct(x + s * t, t, period)
            if bool(c.converged) and same(c):
                a, good = s, c
            else:
                b, bad = s, c
        return good, bad

    # -- one branch --------------------------------------------------------------------------

    def follow(self, first: Correction, tangent, period, index, half=None, merges=()) -> Branch:
        """Continue from the corrected point ``first`` along ``tangent``. ``half``: for a
        switched branch, the period P/2 whose branch it may merge back into at one of the
        period doublings ``merges`` (events of that branch)."""
        s = self.s
        c, t, h = first, np.asarray(tangent, np.float64), s.h0
        pt = self.point(c, period)
        points, events = [pt], []
        psi = test_functions(c.jacobian)
        sigma_dir = self._halves(c, half)
        end = None
        while end is None:
            if len(points) >= s.max_points:
                end = {"reason": "max_points", "value": pt.value, "detail": f"{s.max_points} points"}
                break
            x = c.x
            new = self.correct(x + h * t, t, period)
            ok = bool(new.converged)
            if ok:
                t_new = tangent_at(new.jacobian, t)
                ok = float(t_new @ t) >= s.max_turn
            if not ok:
                failed = int(new.status) != Status.OK
                if failed or h <= s.h_min:
                    good, bad = self._bisect(x, t, h, period, lambda _: True)
                    last = good if good is not None else c
                    status = int(bad.status) if bad is not None else int(new.status)
                    if status != Status.OK:
                        where = self.value(last.x[3])
                        detail = f"one step of the period-{period} orbit turns {STATUS_NAMES[status]}"
                        last_pt = self.point(last, period)
                        if good is not None:
                            points.append(last_pt)
                        events.append(Event("boundary", where, last_pt, detail, index))
                        end = {"reason": "boundary", "value": where, "status": STATUS_NAMES[status], "detail": detail}
                    elif h <= s.h_min:
                        where = self.value(c.x[3])
                        end = {
                            "reason": "not_smooth",
                            "value": where,
                            "detail": f"no correction with steps down to {s.h_min:g} (a non-smooth switch)",
                        }
                    else:
                        h /= 2
                    continue
                h /= 2
                continue
            new_pt = self.point(new, period)
            new_psi = test_functions(new.jacobian)
            new_sigma = self._halves(new, half)
            # Back on the period-P/2 branch (sigma ~ 0, or sigma reversed: the step passed the
            # period doubling where the two meet): the branch ends at that doubling.
            if sigma_dir is not None and (
                np.linalg.norm(self._sigma(new, half)) < 1e-6 or float(self._sigma(new, half) @ sigma_dir) < 0
            ):
                nearest = min(merges, key=lambda e: abs(e.value - new_pt.value), default=None)
                lo, hi = sorted((pt.value, new_pt.value))
                if nearest is not None and lo - 1e-3 * abs(hi - lo) <= nearest.value <= hi + 1e-3 * abs(hi - lo):
                    detail = f"merges into the period-{half} branch at its period doubling"
                    events.append(Event("merge", nearest.value, nearest.point, detail, index))
                    end = {"reason": "merge", "value": nearest.value, "detail": detail}
                    break
            events += self._events_between(c, new, x, t, h, period, psi, new_psi, index)
            c, t, pt, psi, sigma_dir = new, t_new, new_pt, new_psi, new_sigma
            points.append(pt)
            mu = float(c.x[3])
            if mu > 1 or mu < 0:
                end_mu = 1.0 if mu > 1 else 0.0
                last = self.correct(np.concatenate([c.x[:3], [end_mu]]), np.eye(4)[3], period)
                points.pop()
                if bool(last.converged):
                    points.append(self.point(last, period))
                events[:] = [e for e in events if 0 <= self._mu(e.value) <= 1]
                end = {"reason": "range_end", "value": self.value(end_mu), "detail": "the end of the range"}
                break
            if len(points) > 10 and np.linalg.norm(c.x - np.r_[points[0].q, points[0].mu]) < h / 2:
                end = {"reason": "closed", "value": pt.value, "detail": "the branch closed on itself"}
                break
            h = min(h * s.grow, s.h_max) if int(new.iterations) <= s.quick else h
        return Branch(period=period, points=points, events=events, end=end)

    def _mu(self, value):
        return (value - self.start) / (self.stop - self.start)

    def _sigma(self, c: Correction, half):
        return c.orbit[half] - c.orbit[0]

    def _halves(self, c: Correction, half):
        if half is None:
            return None
        d = self._sigma(c, half)
        return d / max(np.linalg.norm(d), 1e-300)

    def _events_between(self, c, new, x, t, h, period, psi, new_psi, index) -> list:
        out = []
        for kind in ("fold", "period_doubling", "neimark_sacker"):
            if np.sign(psi[kind]) == np.sign(new_psi[kind]) or psi[kind] == 0:
                continue
            at = self._locate_root(
                x, t, h, period, lambda cc, k=kind: test_functions(cc.jacobian)[k], psi[kind], new_psi[kind]
            )
            if at is None:
                continue
            ept = self.point(at, period)
            live = ept.eigenvalues[np.argsort(np.abs(ept.eigenvalues))[1:]]
            if kind == "neimark_sacker" and np.all(np.abs(live.imag) < 1e-9):
                continue  # a neutral saddle (real pair with product 1)
            target = {"fold": 1.0, "period_doubling": -1.0}.get(kind)
            if target is not None:
                err = float(np.min(np.abs(ept.eigenvalues - target)))
                detail = f"eigenvalue {target:+g} (to {err:.1e})"
            else:
                err = float(np.max(np.abs(np.abs(live) - 1)))
                angle = float(np.max(np.abs(np.angle(live))))
                detail = f"complex pair on the unit circle (|mu| - 1 = {err:.1e}), angle {angle:.4f} rad"
            out.append(Event(kind, ept.value, ept, detail, index))
        if c.infos.pushoff_class.tolist() != new.infos.pushoff_class.tolist():
            before = tuple(int(k) for k in c.infos.pushoff_class)
            good, bad = self._bisect(
                x, t, h, period, lambda cc: tuple(int(k) for k in cc.infos.pushoff_class) == before
            )
            at = good if good is not None else c
            ept = self.point(at, period)
            after = (new if bad is None or not bool(bad.converged) else bad).infos.pushoff_class
            names = (
                "/".join(PUSHOFF_CLASS_NAMES[k] for k in before),
                "/".join(PUSHOFF_CLASS_NAMES[int(k)] for k in after),
            )
            out.append(Event("pushoff_class", ept.value, ept, f"pushoff class {names[0]} -> {names[1]}", index))
        return sorted(out, key=lambda e: abs(self._mu(e.value) - float(c.x[3])))

    def switch(self, event: Event) -> tuple[Correction, np.ndarray] | None:
        """The first point and tangent of the period-2P branch at a period doubling."""
        pt, period = event.point, event.point.period
        values, vectors = np.linalg.eig(pt.jacobian[:, :3] + np.eye(3))
        v = np.real(vectors[:, np.argmin(np.abs(values + 1))])
        t2 = np.concatenate([v / np.linalg.norm(v), [0.0]])
        # The step leaves along t2 with the period-P branch's own tangent t1 projected out: the
        # plane w . (x - x* - h w) = 0 then meets the period-P branch only far away (through
        # its curvature), and the period-2P branch at amplitude ~ h.
        t1 = tangent_at(pt.jacobian, np.eye(4)[3])
        w = t2 - (t2 @ t1) * t1
        if np.linalg.norm(w) < 1e-6:
            return None
        w /= np.linalg.norm(w)
        x0 = np.concatenate([pt.q, [pt.mu]])
        for h in (self.s.switch_h, -self.s.switch_h, self.s.switch_h / 4, 4 * self.s.switch_h):
            c = self.correct(x0 + h * w, w, 2 * period)
            if bool(c.converged) and np.linalg.norm(c.orbit[period] - c.orbit[0]) > 0.1 * abs(h):
                return c, tangent_at(c.jacobian, np.sign(h) * w)
        return None


def continue_branch(
    params,
    field: str,
    stop: float,
    q0=None,
    period: int = 1,
    start: float | None = None,
    switch: bool = True,
    config: SolverConfig = DEFAULT_CONFIG,
    settings: ContinuationSettings = ContinuationSettings(),
) -> Continuation:
    """Follow the period-``period`` gait of ``params`` in the field ``field`` from ``start``
    (default: ``params``'s value) to ``stop``, with its bifurcations located and (``switch``)
    the period-doubled branches followed; see the module docstring.

    Args:
        params: one walker (scalar ``Params``).
        field: a float field of ``Params`` (``m_b, l, g, b, k, r0, trig, slope, energy``).
        stop, start: the range of the field.
        q0: a liftoff state near the period-P fixed point at ``start``; default: the gait
            ``find_gait`` finds there (its period then replaces ``period``).
    Returns a ``Continuation``: ``branches[0]`` the first branch, then the switched ones.
    Raises ValueError for a bad field, range or start (before any long computation)."""
    from .search import find_gait

    if field not in PARAMETER_FIELDS:
        raise ValueError(f"field must be one of {PARAMETER_FIELDS}, got {field!r}")
    if params.shape != ():
        raise ValueError(f"continue_branch takes one walker, got params of batch shape {params.shape}")
    start = float(getattr(params, field)) if start is None else float(start)
    stop = float(stop)
    if not (np.isfinite(start) and np.isfinite(stop)) or start == stop:
        raise ValueError(f"the range of {field} must be two different finite numbers, got {start} to {stop}")
    params.replace(**{field: start}), params.replace(**{field: stop})  # checks both ends
    if period not in (1, 2, 4, 8):
        raise ValueError(f"period must be 1, 2, 4 or 8, got {period}")
    tracer = _Tracer(field, start, stop, params, config, settings)
    p_start = params.replace(**{field: start})
    if q0 is None:
        gait = find_gait(p_start, config=config)
        if gait.status != "ok":
            return Continuation(
                field,
                start,
                stop,
                [Branch(period, [], [], {"reason": "no_start", "value": start, "detail": gait.search})],
            )
        q0, period = np.asarray(gait.fixed_point), gait.period
    q0 = np.asarray(q0, np.float64)
    if q0.shape != (3,) or not np.all(np.isfinite(q0)):
        raise ValueError(f"q0 must be 3 finite numbers [theta_s', theta_n, theta_n'], got {q0}")
    e4 = np.eye(4)[3]
    first = tracer.correct(np.concatenate([q0, [0.0]]), e4, period)
    if not bool(first.converged):
        reason = STATUS_NAMES[int(first.status)]
        return Continuation(
            field,
            start,
            stop,
            [
                Branch(
                    period,
                    [],
                    [],
                    {
                        "reason": "no_start",
                        "value": start,
                        "detail": f"Newton on G^{period} from q0 did not converge (residual {float(first.residual):.1e}, {reason})",
                    },
                )
            ],
        )
    branches = [tracer.follow(first, tangent_at(first.jacobian, e4), period, 0)]
    if switch:
        queue = [0]
        while queue:
            i = queue.pop(0)
            b = branches[i]
            if 2 * b.period > settings.max_period:
                continue
            for event in b.events:
                if event.type != "period_doubling":
                    continue
                if any(other.parent == i and _near(other, event, tracer) for other in branches):
                    continue  # this doubling is the end of an already switched branch
                sw = tracer.switch(event)
                if sw is None:
                    event.detail += "; no period-doubled branch found"
                    continue
                doublings = [e for e in b.events if e.type == "period_doubling" and e is not event]
                new = tracer.follow(sw[0], sw[1], 2 * b.period, len(branches), half=b.period, merges=doublings)
                # The branch's ends at the doublings, as period-2P orbits (the period-P orbit twice).
                new.points.insert(0, tracer.as_period(event.point, 2 * b.period))
                if new.end["reason"] == "merge":
                    new.points.append(tracer.as_period(new.events[-1].point, 2 * b.period))
                new.parent, new.origin = i, event.value
                branches.append(new)
                queue.append(len(branches) - 1)
    return Continuation(field, start, stop, branches)


def _near(branch: Branch, event: Event, tracer) -> bool:
    """Whether ``branch`` (switched from a period doubling) ends by merging at ``event``."""
    tol = 1e-6 * abs(tracer.stop - tracer.start)
    return branch.end.get("reason") == "merge" and abs(branch.end["value"] - event.value) <= tol
