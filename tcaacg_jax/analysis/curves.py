"""Curves of bifurcations in two parameters: where a fold or a period doubling of a period-P
gait lies in the plane of two ``Params`` fields (e.g. r0 [m] and trig [rad], the axes of
Fig. 3). These curves are the exact edges of the atlas's stable regions.

**Unknowns and parameters.** Two fields f1, f2 with ranges [a1, b1], [a2, b2] are scaled to
the unit square: mu = (mu_1, mu_2) in [0, 1]^2 and

    p(mu) = p_00 + mu_1 (p_10 - p_00) + mu_2 (p_01 - p_00),

with p_00 the base walker at (f1, f2) = (a1, a2), p_10 at (b1, a2) and p_01 at (a1, b2) (every
other field exact). The unknowns are y = (q, mu_1, mu_2) in R^5, q = [theta_s', theta_n,
theta_n'] the liftoff state (rad/s, rad, rad/s).

**Equations** (4 in 5 unknowns, so a curve):

    F(y)   = G^P(q; p(mu)) - q = 0                          (3: a period-P gait)
    psi(y) = s = 0,   [[A + sigma I, b], [c^T, 0]] [v; s] = [0; 1]      (1: the bifurcation)

with ``A = D_qG^P`` (3 x 3) and sigma = +1 for a period doubling (A has the eigenvalue -1),
sigma = -1 for a fold (eigenvalue +1). This is the bordered form of MatCont/AUTO: by Cramer's
rule ``s = -det(A + sigma I) / det(M)``, so s vanishes exactly where ``A + sigma I`` is singular,
but it keeps the scale of the smallest singular value instead of the product of all three
(det would also carry the map's structural zero eigenvalue and the other live one). The
borders b, c are the left and right singular vectors of ``A + sigma I`` for its smallest
singular value at the last accepted point (so M is far from singular near the curve); they
are fixed within one correction and refreshed between points, which leaves the zero set
unchanged.

**Derivatives.** ``H(y) = (F, psi)`` and its 4 x 5 Jacobian come out of one jitted program:
``jax.jacfwd`` of a function that itself takes ``jax.jacfwd`` of the map in q (forward over
forward, through the event times: the map's second derivatives in q and mu). One such
evaluation is what the benchmark counts as a map-Jacobian evaluation.

**Pseudo-arclength continuation.** From a point y_k with unit tangent t_k (the null vector of
DH, oriented by ``[DH; t_{k-1}] t = e_5``), the predictor is ``y_k + h t_k`` and Newton corrects
it on ``H(y) = 0, t_k . (y - y_k - h t_k) = 0`` (5 x 5) until ``max|F| <= tol`` (1e-10) and
``|psi| <= psi_tol`` (1e-8; the eigenvalues of D_qG^P carry the integration's noise, about
1e-8 at the default solver tolerances, so psi cannot be driven lower). The step h (arclength in y: rad/s,
rad and fractions of the ranges together) grows by ``grow`` after a correction in at most
``quick`` iterations, and halves after a failed correction or a tangent that turns by more
than ``acos(max_turn)``, down to ``h_min``. The curve is followed in both directions from the
start, each until

- ``range_edge``: it leaves the square (the last point is corrected onto the edge, mu_i fixed);
- ``boundary``: a step of the orbit fails (its ``Status``) in every correction down to h_min;
- ``step_floor``: the corrections fail down to h_min with the orbit walking: a pushoff-class
  switch where the map is only piecewise smooth and the bifurcation ends (the detail names the
  classes on both sides), or a degenerate point of the curve;
- ``closed``: the curve returns to its start (then the other direction is not followed);
- ``max_points``.

**Start.** A fold or period-doubling ``continuation.Event`` of a one-parameter branch in f1 at
f2 = the base value: y_0 = (q*, mu_1*, mu_2(base)), corrected with mu_2 fixed.

Everything outside the one corrector program (per period and type) is host-side Python.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..hybrid.poincare import DEFAULT_CONFIG
from ..hybrid.programs import saved
from ..hybrid.solver import SolverConfig
from ..model.params import PARAMETER_FIELDS
from ..model.status import PUSHOFF_CLASS_NAMES, STATUS_NAMES, Status
from .continuation import Continuation, Event
from .gait import orbit_steps

CURVE_TYPES = {"period_doubling": 1.0, "fold": -1.0}
"""The curve types and their sigma (``A + sigma I`` singular)."""

LABELS = {"period_doubling": "PD", "fold": "fold"}


class CurveCorrection(eqx.Module):
    """A corrected curve point. y: (q, mu_1, mu_2), shape (5,); residual: the scaled residual
    ``max(max|F| / tol, |psi| / psi_tol)`` (inf where a step fails); psi: the test function;
    converged: residual <= 1 with every step walked; iterations: Newton steps (each one more
    evaluation of H and DH than steps: the predictor's own); jacobian: DH (4 x 5); a:
    ``D_qG^P`` (3 x 3); status: the first failing step's Status (OK when it walks);
    pushoff_class: the P steps' classes, shape (P,)."""

    y: jax.Array
    residual: jax.Array
    psi: jax.Array
    converged: jax.Array
    iterations: jax.Array
    jacobian: jax.Array
    a: jax.Array
    status: jax.Array
    pushoff_class: jax.Array


def class_name(pushoff_class) -> str:
    """The pushoff classes of an orbit's steps as text, e.g. ``ext/ext``."""
    return "/".join(PUSHOFF_CLASS_NAMES[int(k)] for k in pushoff_class)


def params_at(corners, mu):
    """``p_00 + mu_1 (p_10 - p_00) + mu_2 (p_01 - p_00)`` field by field; ``corners`` =
    (p_00, p_10, p_01), ``mu`` shape (2,). Fields equal in all three stay exact."""
    p00, p10, p01 = corners
    return jax.tree_util.tree_map(lambda a, b, c: a + mu[0] * (b - a) + mu[1] * (c - a), p00, p10, p01)


def _evaluate(y, borders, corners, period, kind, config, tol, psi_tol):
    """H(y) (4,), DH (4 x 5), A (3 x 3), status, classes (P,), the scaled residual."""
    sigma = CURVE_TYPES[kind]
    b, c = borders

    def h(y):
        def g(q):
            q_p, status, _, infos = orbit_steps(q, params_at(corners, y[3:]), period, config)
            return q_p, (q_p, status, infos.pushoff_class)

        a, (q_p, status, klass) = jax.jacfwd(g, has_aux=True)(y[:3])
        bordered = jnp.block([[a + sigma * jnp.eye(3), b[:, None]], [c[None, :], jnp.zeros((1, 1))]])
        psi = jnp.linalg.solve(bordered, jnp.eye(4)[3])[3]
        out = jnp.concatenate([q_p - y[:3], psi[None]])
        return out, (out, a, status, klass)

    jac, (res, a, status, klass) = jax.jacfwd(h, has_aux=True)(y)
    scaled = jnp.maximum(jnp.max(jnp.abs(res[:3])) / tol, jnp.abs(res[3]) / psi_tol)
    return res, jac, a, status, klass, jnp.where(status == Status.OK, scaled, jnp.inf)


def correct(
    y_pred,
    tangent,
    borders,
    corners,
    period: int,
    kind: str,
    config: SolverConfig = DEFAULT_CONFIG,
    tol: float = 1e-10,
    psi_tol: float = 1e-8,
    max_iter: int = 8,
) -> CurveCorrection:
    """Newton on ``[H(y); tangent . (y - y_pred)] = 0`` from ``y_pred`` (5 equations; with
    ``tangent = e_4`` or ``e_5`` it fixes mu_1 or mu_2). ``borders`` = (b, c), shapes (3,),
    ``corners`` as in ``params_at``. Stops when ``max|F| <= tol`` and ``|psi| <= psi_tol``,
    after ``max_iter`` Newton steps, when a step of the orbit fails, or when the scaled
    residual grows tenfold. Pure, jit-able.

    ``psi_tol`` is looser than ``tol``: the eigenvalues of D_qG^P carry the integration's
    noise (about 1e-8 at the default tolerances), and psi with them."""
    inf = jnp.asarray(jnp.inf, jnp.float64)
    shapes = jax.eval_shape(lambda: _evaluate(jnp.zeros(5), borders, corners, period, kind, config, tol, psi_tol))
    blank = jax.tree_util.tree_map(lambda sd: jnp.zeros(sd.shape, sd.dtype), shapes)[:-1] + (inf,)

    # The loop state: (evaluations so far, y, _evaluate's six outputs at y, the best residual
    # before them). The first pass only evaluates the predictor, so the map's second-order
    # program is traced once (compile time), not once before the loop and once in it.
    def cond(s):
        it, _, (_, _, _, status, _, norm), best = s
        go_on = (it <= max_iter) & (norm > 1) & (status == Status.OK) & (norm < 10 * best)
        return (it == 0) | go_on

    def body(s):
        it, y, (res, jac, _, _, _, norm), best = s
        system = jnp.where(it > 0, jnp.concatenate([jac, tangent[None]], axis=0), jnp.eye(5))
        dy = jnp.linalg.solve(system, -jnp.concatenate([res, (tangent @ (y - y_pred))[None]]))
        y = y + jnp.where((it > 0) & jnp.all(jnp.isfinite(dy)), dy, 0.0)
        return it + 1, y, _evaluate(y, borders, corners, period, kind, config, tol, psi_tol), jnp.minimum(best, norm)

    y_pred = jnp.asarray(y_pred, jnp.float64)
    it, y, (res, jac, a, status, klass, norm), _ = jax.lax.while_loop(cond, body, (0, y_pred, blank, inf))
    return CurveCorrection(
        y=y,
        residual=norm,
        psi=res[3],
        converged=(norm <= 1) & (status == Status.OK),
        iterations=it - 1,
        jacobian=jac,
        a=a,
        status=status,
        pushoff_class=klass,
    )


_correct_jit = saved(eqx.filter_jit(correct))


def borders_of(a, sigma, previous=None) -> tuple[np.ndarray, np.ndarray]:
    """(b, c): the left and right singular vectors of ``a + sigma I`` (3 x 3) for its smallest
    singular value, signs kept along ``previous`` (b, c) so that psi keeps its sign."""
    u, _, vt = np.linalg.svd(np.asarray(a) + sigma * np.eye(3))
    b, c = u[:, -1], vt[-1]
    if previous is not None:
        b = b if b @ previous[0] >= 0 else -b
        c = c if c @ previous[1] >= 0 else -c
    return b, c


def curve_tangent(jacobian, previous=None) -> np.ndarray:
    """The unit null vector of the 4 x 5 ``jacobian``: with ``t . previous > 0``, or (no
    ``previous``) from the SVD, oriented to increase mu_2 (else mu_1)."""
    jac = np.asarray(jacobian)
    if previous is not None:
        t = np.linalg.solve(np.vstack([jac, previous]), np.eye(5)[4])
        return t / np.linalg.norm(t)
    t = np.linalg.svd(jac)[2][-1]
    lead = t[4] if abs(t[4]) > 1e-9 else t[3]
    return t if lead >= 0 else -t


@dataclass
class CurvePoint:
    """One point of a curve: ``values`` (f1, f2) in the fields' units, ``mu`` (2,) their
    fractions of the ranges, ``q`` (3,) the period-P fixed point (rad/s, rad, rad/s), the
    eigenvalues of D_qG^P (3,), and the orbit's pushoff classes (P,)."""

    values: tuple
    mu: np.ndarray
    q: np.ndarray
    eigenvalues: np.ndarray
    pushoff_class: tuple

    def as_dict(self) -> dict:
        return {
            "values": [float(v) for v in self.values],
            "fixed_point": [float(v) for v in self.q],
            "eigenvalues": [[float(e.real), float(e.imag)] for e in self.eigenvalues],
            "pushoff_class": class_name(self.pushoff_class),
        }


@dataclass
class BifurcationCurve:
    """A curve of ``type`` (``fold`` or ``period_doubling``) of period-``period`` gaits in
    (``field1``, ``field2``) over ``range1`` x ``range2``. ``points`` run along the curve
    (the backward half reversed, then the forward one); ``start`` is the index of the start
    point; ``ends``: ``{"backward": ..., "forward": ...}``, each a dict with ``reason``
    (module docstring), ``values`` and ``detail``; ``evaluations``: evaluations of H and DH
    (one forward-over-forward map Jacobian each); ``seconds``: wall time."""

    type: str
    period: int
    field1: str
    field2: str
    range1: tuple
    range2: tuple
    points: list
    start: int
    ends: dict
    evaluations: int = 0
    seconds: float = 0.0
    class_switches: list = field(default_factory=list)

    def values(self) -> np.ndarray:
        """The points' (f1, f2), shape (n, 2)."""
        return np.array([pt.values for pt in self.points]).reshape(-1, 2)

    def as_dict(self) -> dict:
        return {
            "type": self.type,
            "period": self.period,
            "fields": [self.field1, self.field2],
            "ranges": [list(self.range1), list(self.range2)],
            "points": [pt.as_dict() for pt in self.points],
            "start": self.start,
            "ends": self.ends,
            "evaluations": self.evaluations,
            "seconds": self.seconds,
            "class_switches": self.class_switches,
        }


@dataclass(frozen=True)
class CurveSettings:
    """Step control and tolerances of ``bifurcation_curve`` (arclength in y = (q, mu)).

    h0, h_min, h_max: first, smallest and largest step; grow: factor after a quick correction
    (<= ``quick`` Newton iterations); tol, psi_tol: Newton residuals on F and psi; max_iter: Newton
    iterations per correction; max_turn: smallest cosine between successive tangents;
    max_points: per direction."""

    h0: float = 0.01
    h_min: float = 1e-5
    h_max: float = 0.1
    grow: float = 1.5
    quick: int = 3
    tol: float = 1e-10
    psi_tol: float = 1e-8
    max_iter: int = 8
    max_turn: float = 0.9
    max_points: int = 1000


class _Curve:
    """Follows one curve of type ``kind`` over the unit square of (mu_1, mu_2)."""

    def __init__(self, params, field1, range1, field2, range2, kind, period, config, settings):
        self.fields = (field1, field2)
        self.ranges = (tuple(map(float, range1)), tuple(map(float, range2)))
        (a1, b1), (a2, b2) = self.ranges
        p00 = params.replace(**{field1: a1, field2: a2})
        self.corners = (p00, p00.replace(**{field1: b1}), p00.replace(**{field2: b2}))
        self.kind, self.sigma, self.period = kind, CURVE_TYPES[kind], period
        self.config, self.s = config, settings
        self.evaluations = 0

    def values(self, mu) -> tuple:
        return tuple(lo + float(m) * (hi - lo) for m, (lo, hi) in zip(mu, self.ranges))

    def correct(self, y_pred, tangent, borders) -> CurveCorrection:
        out = _correct_jit(
            jnp.asarray(y_pred, jnp.float64),
            jnp.asarray(tangent, jnp.float64),
            tuple(jnp.asarray(v) for v in borders),
            self.corners,
            self.period,
            self.kind,
            self.config,
            self.s.tol,
            self.s.psi_tol,
            self.s.max_iter,
        )
        out = jax.tree_util.tree_map(np.asarray, out)
        self.evaluations += int(out.iterations) + 1
        return out

    def point(self, c: CurveCorrection) -> CurvePoint:
        return CurvePoint(
            values=self.values(c.y[3:]),
            mu=c.y[3:].copy(),
            q=c.y[:3].copy(),
            eigenvalues=np.linalg.eigvals(c.a),
            pushoff_class=tuple(int(k) for k in c.pushoff_class),
        )

    def _edge(self, c, new, borders):
        """The correction on the edge of the square that the step from ``c`` to ``new``
        crossed (mu_i fixed there), and a description of the edge."""
        over = np.maximum(new.y[3:] - 1.0, 0.0) + np.maximum(-new.y[3:], 0.0)
        i = int(np.argmax(over / np.maximum(np.abs(new.y[3:] - c.y[3:]), 1e-300)))
        edge = 1.0 if new.y[3 + i] > 1 else 0.0
        frac = (edge - c.y[3 + i]) / (new.y[3 + i] - c.y[3 + i])
        pred = c.y + frac * (new.y - c.y)
        pred[3 + i] = edge
        on_edge = self.correct(pred, np.eye(5)[3 + i], borders)
        name, (lo, hi) = self.fields[i], self.ranges[i]
        return on_edge, f"{name} = {lo + edge * (hi - lo):g} (the {'end' if edge else 'start'} of its range)"

    def follow(self, first: CurveCorrection, tangent, borders):
        """Points from ``first`` (excluded) along ``tangent``; returns (points, end,
        class switches)."""
        s = self.s
        c, t, h = first, np.asarray(tangent), s.h0
        start_y = first.y.copy()
        points, switches = [], []
        beyond = set()  # pushoff classes of the corrections refused since the last point
        while True:
            if len(points) >= s.max_points:
                return (
                    points,
                    {"reason": "max_points", "values": self.values(c.y[3:]), "detail": f"{s.max_points} points"},
                    switches,
                )
            new = self.correct(c.y + h * t, t, borders)
            ok = bool(new.converged)
            if ok:
                t_new = curve_tangent(new.jacobian, t)
                ok = float(t_new @ t) >= s.max_turn
            if not ok:
                beyond.add(class_name(new.pushoff_class))
                if h / 2 >= s.h_min:
                    h /= 2
                    continue
                where = self.values(c.y[3:])
                if int(new.status) != Status.OK:
                    name = STATUS_NAMES[int(new.status)]
                    return (
                        points,
                        {
                            "reason": "boundary",
                            "values": where,
                            "status": name,
                            "detail": f"one step of the period-{self.period} orbit turns {name}",
                        },
                        switches,
                    )
                # At a pushoff-class switch the map is only piecewise smooth: a curve that ends
                # there meets the switching surface (the corrections tried beyond it, at one step
                # size or another, land on the other side's branch or none), which the detail names.
                here = class_name(c.pushoff_class)
                detail = f"no correction with steps down to {s.h_min:g} at pushoff class {here}"
                if others := sorted(beyond - {here}):
                    detail += f" (the corrections beyond land in class {', '.join(others)}: a non-smooth switch)"
                return points, {"reason": "step_floor", "values": where, "detail": detail}, switches
            if np.any(new.y[3:] > 1) or np.any(new.y[3:] < 0):
                on_edge, detail = self._edge(c, new, borders)
                last = on_edge if bool(on_edge.converged) else c
                if bool(on_edge.converged):
                    points.append(self.point(on_edge))
                return points, {"reason": "range_edge", "values": self.values(last.y[3:]), "detail": detail}, switches
            pt = self.point(new)
            if c.pushoff_class.tolist() != new.pushoff_class.tolist():
                switches.append(
                    {
                        "values": list(pt.values),
                        "detail": f"pushoff class {class_name(c.pushoff_class)} -> {class_name(new.pushoff_class)}",
                    }
                )
            points.append(pt)
            beyond.clear()
            if len(points) > 10 and np.linalg.norm(new.y - start_y) < h / 2:
                return (
                    points,
                    {"reason": "closed", "values": pt.values, "detail": "the curve closed on itself"},
                    switches,
                )
            borders = borders_of(new.a, self.sigma, borders)
            h = min(h * s.grow, s.h_max) if int(new.iterations) <= s.quick else h
            c, t = new, t_new


def bifurcation_curve(
    params,
    event: Event,
    field1: str,
    range1: tuple,
    field2: str,
    range2: tuple,
    config: SolverConfig = DEFAULT_CONFIG,
    settings: CurveSettings = CurveSettings(),
) -> BifurcationCurve:
    """The curve in (``field1``, ``field2``) through a fold or period doubling ``event`` of a
    one-parameter branch in ``field1`` (``continuation.continue_branch``), followed in both
    directions over ``range1`` x ``range2``; see the module docstring.

    Args:
        params: one walker (scalar ``Params``); its ``field2`` is the value at which the
            event was found (and every other field is kept).
        event: an ``Event`` of type ``fold`` or ``period_doubling`` (its ``value`` is the
            field1 value, its ``point`` the period-P fixed point there).
        field1, field2: two different float fields of ``Params`` (r0 [m], trig [rad], ...).
        range1, range2: (lo, hi) of each field, containing the start.
    Returns a ``BifurcationCurve``. Raises ValueError for a bad event, field or range
    (before any long computation)."""
    t0 = time.perf_counter()
    if event.type not in CURVE_TYPES:
        raise ValueError(f"event must be one of {tuple(CURVE_TYPES)}, got {event.type!r}")
    if event.point is None:
        raise ValueError("event has no branch point")
    for name in (field1, field2):
        if name not in PARAMETER_FIELDS:
            raise ValueError(f"fields must be among {PARAMETER_FIELDS}, got {name!r}")
    if field1 == field2:
        raise ValueError(f"field1 and field2 must differ, got {field1!r} twice")
    if params.shape != ():
        raise ValueError(f"bifurcation_curve takes one walker, got params of batch shape {params.shape}")
    start = (float(event.value), float(getattr(params, field2)))
    for name, (lo, hi), v in zip((field1, field2), (range1, range2), start):
        if not (np.isfinite(lo) and np.isfinite(hi) and lo != hi and min(lo, hi) <= v <= max(lo, hi)):
            raise ValueError(f"the range of {name} must be two different finite numbers around {v:g}, got {lo} to {hi}")
        params.replace(**{name: lo}), params.replace(**{name: hi})  # checks both ends
    tracer = _Curve(params, field1, range1, field2, range2, event.type, event.point.period, config, settings)
    mu0 = np.array([(v - lo) / (hi - lo) for v, (lo, hi) in zip(start, tracer.ranges)])
    a0 = np.asarray(event.point.jacobian)[:, :3] + np.eye(3)
    borders = borders_of(a0, tracer.sigma)
    first = tracer.correct(np.concatenate([event.point.q, mu0]), np.eye(5)[4], borders)
    curve = BifurcationCurve(
        type=event.type,
        period=event.point.period,
        field1=field1,
        field2=field2,
        range1=tracer.ranges[0],
        range2=tracer.ranges[1],
        points=[],
        start=0,
        ends={},
    )
    if not bool(first.converged):
        detail = f"no correction at the event (residual {float(first.residual):.1e}, {STATUS_NAMES[int(first.status)]})"
        curve.ends = {d: {"reason": "no_start", "values": start, "detail": detail} for d in ("backward", "forward")}
    else:
        borders = borders_of(first.a, tracer.sigma, borders)
        t = curve_tangent(first.jacobian)
        forward, curve.ends["forward"], switches = tracer.follow(first, t, borders)
        if curve.ends["forward"]["reason"] == "closed":
            backward, curve.ends["backward"], back_switches = [], curve.ends["forward"], []
        else:
            backward, curve.ends["backward"], back_switches = tracer.follow(first, -t, borders)
        curve.points = backward[::-1] + [tracer.point(first)] + forward
        curve.start = len(backward)
        curve.class_switches = back_switches[::-1] + switches
    curve.evaluations = tracer.evaluations
    curve.seconds = time.perf_counter() - t0
    return curve


@dataclass
class TwoParameter:
    """The curves traced from the fold and period-doubling events of a ``Continuation`` in
    (``field1``, ``field2``): the CLI's ``--two-param`` result."""

    field1: str
    field2: str
    range1: tuple
    range2: tuple
    curves: list
    skipped: list

    def as_dict(self) -> dict:
        return {
            "fields": [self.field1, self.field2],
            "ranges": [list(self.range1), list(self.range2)],
            "curves": [c.as_dict() for c in self.curves],
            "skipped": self.skipped,
        }

    def summary(self) -> list:
        """One line per curve (and per skipped event)."""
        lines = []
        for i, c in enumerate(self.curves):
            v = c.values()
            lines.append(
                f"curve {i}: {c.type} of period {c.period}, {len(c.points)} points, {c.field1} "
                f"{v[:, 0].min():.6g} .. {v[:, 0].max():.6g}, {c.field2} {v[:, 1].min():.6g} .. {v[:, 1].max():.6g}; "
                f"ends: {c.ends['backward']['reason']} ({c.ends['backward']['detail']}), "
                f"{c.ends['forward']['reason']} ({c.ends['forward']['detail']}); {c.seconds:.1f} s"
            )
        return lines + [f"skipped: {s}" for s in self.skipped]


def continue_two_param(
    params,
    continuation: Continuation,
    field2: str,
    start2: float,
    stop2: float,
    config: SolverConfig = DEFAULT_CONFIG,
    settings: CurveSettings = CurveSettings(),
) -> TwoParameter:
    """Every fold and period doubling of ``continuation`` (all its branches) continued in
    (``continuation.parameter``, ``field2``) over the continuation's range x [start2, stop2].
    An event that lies on a curve already traced (within 1e-6 of the ranges, same type and
    period) is skipped, so the two period doublings joined by one curve give one curve.
    ``params``: the walker the continuation was run for (its ``field2`` is the start's)."""
    field1, range1, range2 = continuation.parameter, (continuation.start, continuation.stop), (start2, stop2)
    curves, skipped = [], []
    for event in continuation.events:
        if event.type not in CURVE_TYPES or event.point is None:
            continue
        here = np.array(
            [
                (event.value - range1[0]) / (range1[1] - range1[0]),
                (float(getattr(params, field2)) - range2[0]) / (range2[1] - range2[0]),
            ]
        )
        on = [
            i
            for i, c in enumerate(curves)
            if c.type == event.type
            and c.period == event.point.period
            and len(c.points)
            and np.min(np.linalg.norm(np.array([pt.mu for pt in c.points]) - here, axis=1)) < 1e-6
        ]
        if on:
            skipped.append(f"{event.type} at {field1} = {event.value:.10g} lies on curve {on[0]}")
            continue
        curves.append(bifurcation_curve(params, event, field1, range1, field2, range2, config, settings))
    return TwoParameter(field1, field2, tuple(map(float, range1)), tuple(map(float, range2)), curves, skipped)
