"""Derivatives of gaits with respect to the parameters, by the implicit function theorem.

A period-P gait is a fixed point ``q*(p)`` of the return map (``gait.return_map``),

    G^P(q*, p) = q*,        q = [theta_s' (rad/s), theta_n (rad), theta_n' (rad/s)].

Where ``I - D_q G^P`` is invertible the implicit function theorem gives

    dq*/dp = (I - D_q G^P)^{-1} D_p G^P        (3 x n_p, at (q*(p), p)),

so q* is found by Newton (``gait.fixed_point``, not differentiated: no derivative goes
through its iterations) and its derivative is one 3 x 3 linear solve with the map's
Jacobians, which forward-mode autodiff gets through the events (``test_derivatives.py``).

Both public functions are ``jax.custom_jvp`` rules whose tangent is *linear in the parameter
tangents with matrices computed from primals*: forward mode (``jax.jvp``, ``jax.jacfwd``,
``jax.linearize``) evaluates it, and reverse mode (``jax.grad``, ``jax.jacrev``) is its
transpose, which JAX derives. The matrices are always computed in forward mode through the
map (the forward-mode twin ``forward_config(config)`` of the solver settings: same
tolerances), so reverse mode never runs a reverse pass through an ODE solve and works with
either ``config.adjoint``.

- ``gait_fixed_point(params, q_guess)``: q*(p), with the rule
  ``dq* = (I - D_qG^P)^{-1} (D_pG^P . dp)``. A quantity ``f(q*, p)`` of the caller's is
  differentiated by composition, ``f(gait_fixed_point(p, q0).q, p)``, autodiff doing the
  chain rule ``df/dp = d_q f . dq*/dp + d_p f``; if ``f`` runs the map itself, ``jax.grad``
  needs ``f`` to use ``SolverConfig(adjoint="reverse")`` (an example in the docstring).
- ``gait_metrics(params, q_guess)``: q* and, at it, the period averages of speed, mCoT, step
  length and step time and the eigenvalues of ``D_qG^P(q*(p), p)``, with a smoothness flag.
  All their tangents come from one forward-over-forward jet of the map at (q*, p): first
  derivatives of G^P and of the step quantities, second derivatives of G^P for the
  eigenvalues (``d eig = eig'(J) . (D_q J dq* + D_p J dp)``).

The differentiable parameters are the float fields of ``Params`` (m_b, l, g, b, k, r0, trig,
slope, energy); ``mode`` is static. Differentiate with respect to any subset by building the
``Params`` inside the differentiated function, e.g.
``jax.jacfwd(lambda th: gait_metrics(p.replace(trig=th[0], r0=th[1]), q0).speed)``. Only the
fields that carry a tangent are differentiated (the rules see the others as symbolic zeros),
so the cost grows with the number of parameters differentiated, not with all nine.

Smoothness. The map is only piecewise smooth in p: the derivative is that of the smooth piece
p lies on, and it means nothing where p is on (or numerically at) a boundary between pieces,
where Newton did not converge, where the orbit fails, or where ``I - D_q G^P`` is singular
(an eigenvalue 1: a fold of the gait family). ``gait_metrics`` reports ``smooth`` with a
``reason`` (``Smoothness``) and the numbers it was decided on; ``smoothness`` documents the
tests. Nothing is masked: the derivative is returned as computed, and the caller checks the
flag.

Everything here is a pure function of arrays: it jits (``period``, ``config`` and the Newton
settings static, e.g. ``eqx.filter_jit``) and vmaps over parameter points (one walker per
call, ``params.shape == ()``; batch with ``jax.vmap``). The heavy pieces (Newton, the orbit,
its jets) are ``eqx.filter_jit`` programs of their own: inlined under an outer jit, and
compiled once and reused by eager calls.
"""

import dataclasses
import enum
import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero

from ..hybrid.poincare import DEFAULT_CONFIG, step
from ..hybrid.programs import saved
from ..hybrid.solver import SolverConfig
from ..model import guards
from ..model.params import PARAMETER_FIELDS
from ..model.status import PushoffClass, Status
from .gait import FixedPoint, fixed_point, return_map


class Smoothness(enum.IntEnum):
    """Why a gait's parameter derivative can(not) be trusted (``GaitMetrics.reason``).

    The codes are tested in this order and the first that applies is reported."""

    SMOOTH = 0  # every check passed
    FAILED = 1  # a step of the orbit fails (status != OK): no gait, no derivative
    NOT_CONVERGED = 2  # Newton's residual is above tol: q is not a fixed point
    SINGULAR = 3  # cond(I - D_qG^P) > cond_max: near an eigenvalue 1 (fold), dq*/dp unreliable
    NEAR_SWITCH = 4  # an event boundary is within margin_tol (pushoff class change, kink)
    EIG_DEGENERATE = 5  # q and the step quantities are smooth, max_abs_eig is not (see below)


SMOOTHNESS_NAMES = tuple(s.name.lower() for s in Smoothness)


class GaitMetrics(eqx.Module):
    """Gait quantities at the period-P fixed point (scalars per walker; batched under vmap).

    Differentiable in the parameters (forward and reverse mode, see the module docstring):
        q: the fixed point [theta_s' (rad/s), theta_n (rad), theta_n' (rad/s)], shape (3,).
        speed: period average of d_i / T_i [m/s].
        mcot: period average of the mechanical cost of transport (dimensionless).
        step_length: period average of d_i [m].
        step_time: period average of T_i [s].
        eigenvalues: of D_qG^P(q*) (complex, (3,); one is exactly zero).
        max_abs_eig: their largest modulus lambda_max (< 1: stable).
    Not differentiable (flags and diagnostics):
        pushoff_class: ``PushoffClass`` of each step of the orbit, shape (P,).
        smooth: q and the step quantities are differentiable here (``reason`` is SMOOTH or
            EIG_DEGENERATE).
        eig_smooth: max_abs_eig (and the eigenvalues) are differentiable too (SMOOTH).
        reason: ``Smoothness`` code.
        margin: distance to the nearest event boundary (dimensionless, see ``smoothness``).
        condition: 2-norm condition number of I - D_qG^P.
        eig_margin: separation of the eigenvalues that decide lambda_max (see ``smoothness``).
        converged, status, residual, iterations: Newton's, as in ``gait.FixedPoint``.
    """

    q: jax.Array
    speed: jax.Array
    mcot: jax.Array
    step_length: jax.Array
    step_time: jax.Array
    eigenvalues: jax.Array
    max_abs_eig: jax.Array
    pushoff_class: jax.Array
    smooth: jax.Array
    eig_smooth: jax.Array
    reason: jax.Array
    margin: jax.Array
    condition: jax.Array
    eig_margin: jax.Array
    converged: jax.Array
    status: jax.Array
    residual: jax.Array
    iterations: jax.Array


def forward_config(config: SolverConfig) -> SolverConfig:
    """``config`` with ``adjoint="forward"``: what Newton and ``jax.jacfwd`` need."""
    return dataclasses.replace(config, adjoint="forward")


def _perturbed(dparams) -> tuple:
    """The parameter fields whose tangent is not a symbolic zero (static, at trace time)."""
    return tuple(n for n in PARAMETER_FIELDS if not isinstance(getattr(dparams, n), SymbolicZero))


def _with_fields(params, names, values):
    """``params`` with the fields ``names`` replaced by ``values`` (no range check)."""
    return eqx.tree_at(lambda p: tuple(getattr(p, n) for n in names), params, tuple(values))


def _contract(columns, dparams, names):
    """``sum_n columns[n] * dparams.n``: a Jacobian (a tuple of per-field columns, each of the
    output's shape) applied to the parameter tangents. Linear in ``dparams``."""
    return sum(c * getattr(dparams, n) for c, n in zip(columns, names))


# --- the map and its derivatives at a point, jitted once per static setting ------------------
# Each piece below is its own ``eqx.filter_jit`` program: under an outer jit they are inlined;
# called eagerly they run on concrete primals and are compiled once per static setting and
# reused at every parameter point. (JAX keys its trace cache on the transformation context
# too: eager ``jax.linearize``/``jax.grad`` share the compilations, an eager ``jax.jacfwd``,
# being a vmap, compiles them once more.)


def _orbit(q, params, period: int, config: SolverConfig):
    """The P steps of the orbit from q: ``(G^P(q), quantities, infos, records)``.

    quantities = [speed (m/s), mcot, step_length (m), step_time (s)], period averages, (4,);
    infos, records: every step's ``StepInfo`` and ``StepRecord``, stacked (P,)."""

    def one(q, _):
        q_next, info, record = step(q, params, config)
        return q_next, (info, record)

    q_p, (infos, records) = jax.lax.scan(one, q, length=period)
    quantities = jnp.stack(
        [jnp.mean(infos.speed), jnp.mean(infos.mcot), jnp.mean(infos.step_length), jnp.mean(infos.step_time)]
    )
    return q_p, quantities, infos, records


def _jet(q, params, period: int, config: SolverConfig):
    """``D_qG^P(q)`` (3, 3) by forward mode, with the orbit ``_orbit(q, ...)`` as aux."""

    def g(q):
        out = _orbit(q, params, period, config)
        return out[0], out

    return jax.jacfwd(g, has_aux=True)(q)


@saved
@eqx.filter_jit
def _primal(q, params, period, config):
    return _jet(q, params, period, config)


@saved
@eqx.filter_jit
def _first_order(q, params, names, period, config):
    """``(D_qG^P, D_pG^P)`` at (q, params): a (3, 3) matrix and one (3,) column per field in
    ``names``, by forward mode."""

    def g(q, values):
        return return_map(q, _with_fields(params, names, values), period, config)[0]

    return jax.jacfwd(g, argnums=(0, 1))(q, tuple(getattr(params, n) for n in names))


@saved
@eqx.filter_jit
def _second_order(q, params, names, period, config):
    """Derivatives with respect to (q, the fields ``names``) of ``(G^P, D_qG^P, quantities)``
    at (q, params): forward over forward through the map. Each entry is a pair (d/dq, tuple of
    d/dp_n): shapes ((3, 3), (3,)), ((3, 3, 3), (3, 3)), ((4, 3), (4,))."""

    def h(q, values):
        jac, (g, quantities, _, _) = _jet(q, _with_fields(params, names, values), period, config)
        return g, jac, quantities

    return jax.jacfwd(h, argnums=(0, 1))(q, tuple(getattr(params, n) for n in names))


def _zero_tangent(x):
    """A zero tangent for x: float0 for integer and boolean arrays."""
    if jnp.issubdtype(x.dtype, jnp.inexact):
        return jnp.zeros_like(x)
    return np.zeros(x.shape, dtype=jax.dtypes.float0)


# --- q*(p): Newton for the value, the implicit function theorem for the derivative ---------


@functools.partial(jax.custom_jvp, nondiff_argnums=(2, 3))
def _implicit_q(params, q_star, period, config):
    """Identity on a solved fixed point ``q_star`` of ``G^P(., params)``, whose derivative
    with respect to ``params`` is given by the implicit function theorem (``q_star``'s own
    tangent is ignored: it comes from a non-differentiated Newton solve)."""
    return q_star


@functools.partial(_implicit_q.defjvp, symbolic_zeros=True)
def _implicit_q_jvp(period, config, primals, tangents):
    params, q_star = primals
    dparams, _ = tangents
    # Calling the custom_jvp function itself (not returning q_star) is meant to keep
    # higher-order derivatives right (q then carries this rule's tangent at an outer level of
    # autodiff); only first derivatives are tested.
    q = _implicit_q(params, q_star, period, config)
    names = _perturbed(dparams)
    if not names:
        return q, jnp.zeros_like(q)
    dg_dq, dg_dp = _first_order(q, params, names, period, config)
    dg_dq, dg_dp = _where_finite(jnp.asarray(True), dg_dq, dg_dp)
    # (I - D_qG^P) dq* = D_pG^P dp: the matrix and the columns come from primals only, so the
    # rule is linear in dp and JAX transposes it for reverse mode.
    dq = jnp.linalg.solve(jnp.eye(3) - dg_dq, _contract(dg_dp, dparams, names))
    return q, dq


def _where_finite(ok, jac, *columns):
    """``(jac, *columns)`` where ``ok`` and they are all finite, else zeros: at a failing orbit
    (``gait_metrics`` flags it ``FAILED``) the derivative is zero rather than NaN, in forward and
    reverse mode alike (a NaN matrix would make even a zero cotangent NaN)."""
    leaves = jax.tree_util.tree_leaves((jac, columns))
    ok = ok & jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in leaves]))
    return jax.tree_util.tree_map(lambda x: jnp.where(ok, x, jnp.zeros_like(x)), (jac, *columns))


def gait_fixed_point(
    params, q_guess, period: int = 1, config: SolverConfig = DEFAULT_CONFIG, tol: float = 1e-9, max_iter: int = 30
) -> FixedPoint:
    """The period-P fixed point ``q*(params)`` of ``G^P(q, params) = q``, differentiable in
    ``params`` by the implicit function theorem.

    Args:
        params: one walker (``params.shape == ()``); batch with ``jax.vmap``.
        q_guess: Newton's start (shape (3,)), e.g. the fixed point of a neighbouring parameter
            point. Not differentiated (q* does not depend on it locally).
        period: P, the number of steps of the orbit.
        config: solver settings. Newton and the derivative's matrices always use its
            forward-mode twin ``forward_config(config)`` (same tolerances); its ``adjoint``
            matters only to what the caller does with q itself (a function of q that runs the
            map needs ``"reverse"`` under ``jax.grad``).
        tol, max_iter: Newton's (``gait.fixed_point``).

    Returns:
        ``gait.FixedPoint`` whose ``q`` has the derivative

            dq*/dp = (I - D_qG^P)^{-1} D_pG^P        (3 x n_p)

        evaluated at (q*, p), in forward and reverse mode. Its other fields (residual,
        converged, eigenvalues, ...) are constants to autodiff; ``gait_metrics`` has
        differentiable eigenvalues and the smoothness flag. No differentiation goes through
        the Newton iterations; where Newton did not converge (``converged`` False) the
        derivative is that of a non-solution.

    A function ``f(q*, p)`` is differentiated by composition, e.g. with
    ``cfg = SolverConfig(adjoint="reverse")``::

        def speed(p):
            q = gait_fixed_point(p, q0, config=cfg).q
            return poincare_map(q, p, cfg)[1].speed

        jax.grad(lambda trig: speed(p.replace(trig=trig)))(p.trig)
    """
    _check_one_walker(params, q_guess, "gait_fixed_point")
    config = forward_config(config)
    fp = _solve(params, q_guess, period, config, tol, max_iter)
    return eqx.tree_at(lambda f: f.q, fp, _implicit_q(params, fp.q, period, config))


def _solve(params, q_guess, period, config, tol, max_iter) -> FixedPoint:
    """Newton's ``FixedPoint``, every field a constant to autodiff."""
    q_guess = jax.lax.stop_gradient(jnp.asarray(q_guess, jnp.float64))
    return jax.lax.stop_gradient(fixed_point(q_guess, jax.lax.stop_gradient(params), period, config, tol, max_iter))


def _check_one_walker(params, q_guess, name):
    if params.shape != ():
        raise ValueError(f"{name} takes one walker (params.shape == ()), got {params.shape}: use jax.vmap")
    if jnp.shape(q_guess) != (3,):
        raise ValueError(f"q_guess must have shape (3,) ([theta_s', theta_n, theta_n']), got {jnp.shape(q_guess)}")


# --- the gait's quantities at q*(p), with all derivatives from one second-order jet -----------


@functools.partial(jax.custom_jvp, nondiff_argnums=(2, 3))
def _gait(params, q_star, period, config):
    """``(q, D_qG^P, quantities, infos, records)`` at a solved fixed point ``q_star``, where q
    and everything evaluated at it depend on ``params`` through q*(params) (implicit function
    theorem) and directly. infos and records are constants to autodiff (flags)."""
    jac, (_, quantities, infos, records) = _primal(q_star, params, period, config)
    return q_star, jac, quantities, infos, records


@functools.partial(_gait.defjvp, symbolic_zeros=True)
def _gait_jvp(period, config, primals, tangents):
    params, q_star = primals
    dparams, _ = tangents
    out = _gait(params, q_star, period, config)
    q, jac, quantities, infos, records = out
    names = _perturbed(dparams)
    no_tangent = jax.tree_util.tree_map(_zero_tangent, (infos, records))
    if not names:
        return out, (jnp.zeros_like(q), jnp.zeros_like(jac), jnp.zeros_like(quantities)) + no_tangent
    (_, dg_dp), (djac_dq, djac_dp), (dquant_dq, dquant_dp) = _second_order(q, params, names, period, config)
    walks = jnp.all(infos.status == Status.OK)
    jac_used, dg_dp, djac_dq, djac_dp, dquant_dq, dquant_dp = _where_finite(
        walks, jac, dg_dp, djac_dq, djac_dp, dquant_dq, dquant_dp
    )
    # Linear in dp, with every matrix from primals (so reverse mode is its transpose):
    #   dq* = (I - D_qG^P)^{-1} D_pG^P dp,   d(.) = d(.)/dq dq* + d(.)/dp dp.
    dq = jnp.linalg.solve(jnp.eye(3) - jac_used, _contract(dg_dp, dparams, names))
    djac = djac_dq @ dq + _contract(djac_dp, dparams, names)
    dquant = dquant_dq @ dq + _contract(dquant_dp, dparams, names)
    return out, (dq, djac, dquant) + no_tangent


# --- the smoothness flag ---------------------------------------------------------------------


def _step_margin(info, record, p):
    """Distance of one step to the nearest boundary between smooth pieces of the map
    (dimensionless; +inf when none applies). See ``smoothness``."""
    tau = guards.time_scale(p)
    seg = record.segments
    # Coincident events: every event-delimited phase of the step must have positive length.
    used = seg.t1 > seg.t0
    gaps = jnp.min(jnp.where(used, (seg.t1 - seg.t0) / tau, jnp.inf))
    ds = jnp.where(p.r0_eff > 0, (record.liftoff_time - record.strike_time) / tau, jnp.inf)
    margin = jnp.minimum(gaps, ds)
    if p.mode != "spring":
        return margin
    ext = info.pushoff_class == PushoffClass.EXT
    # Pre- vs post-collision pushoff: for a step that pushes in single support, the time from
    # the pushoff start to heel strike; for one that does not, the pushoff guard at the strike
    # (its distance to being met there).
    missed = guards.pushoff_guard(record.strike_state, p)
    lead = jnp.where(ext, (record.strike_time - info.pushoff_time) / tau, missed)
    # The pushoff start is the later of two conditions (guards.pushoff_guard is their max):
    # where both hold at once the start time switches from one to the other with a kink.
    y = seg.y0[jnp.argmax(seg.extending)]
    enabled, overcome = guards.pushoff_conditions(y, p)
    kink = jnp.where(ext, jnp.abs(enabled - overcome), jnp.inf)
    return jnp.where(p.r0 > 0, jnp.minimum(margin, jnp.minimum(lead, kink)), margin)


def _eig_margin(eigenvalues):
    """How far lambda_max = max |eig| is from non-differentiable: the smallest distance between
    two eigenvalues (a double eigenvalue; also a complex pair about to turn real), and the gap
    between the largest modulus and the next one that is not its complex conjugate."""
    lam = eigenvalues[jnp.argsort(-jnp.abs(eigenvalues))]
    mod = jnp.abs(lam)
    distance = jnp.min(jnp.abs(lam[jnp.array([0, 0, 1])] - lam[jnp.array([1, 2, 2])]))
    gap = jnp.where(jnp.imag(lam[0]) != 0, mod[0] - mod[2], mod[0] - mod[1])
    return jnp.minimum(distance, gap)


def smoothness(fp, infos, records, jac, eigenvalues, params, margin_tol=1e-6, cond_max=1e6, eig_tol=1e-6):
    """The smoothness flag of a gait: ``(reason, margin, condition, eig_margin)``.

    Args:
        fp: Newton's ``FixedPoint``; infos, records: the orbit's steps (``StepInfo``,
            ``StepRecord`` stacked (P,)); jac: ``D_qG^P`` at fp.q; eigenvalues: of jac.
        margin_tol: smallest event margin accepted (dimensionless).
        cond_max: largest condition number of ``I - D_qG^P`` accepted.
        eig_tol: smallest eigenvalue separation accepted for lambda_max.

    The checks, in order (``Smoothness``):

    1. FAILED / NOT_CONVERGED: every step of the orbit walks (status OK) and Newton's residual
       is below its tol.
    2. SINGULAR: ``cond_2(I - D_qG^P) <= cond_max``. The derivative is a solve with this
       matrix: its relative error is about cond x the map's (the default 1e6 x rtol 1e-11 is
       ~1e-5), and cond diverges at an eigenvalue 1 (a fold, where the gait ends). An
       eigenvalue -1 (period doubling) leaves the period-P orbit smooth: it only stops being
       the attractor, which ``max_abs_eig`` (< 1) tells.
    3. NEAR_SWITCH: ``margin >= margin_tol``, the minimum over the orbit's steps of
       a. every event-delimited phase's duration / sqrt(l/g) (single-support segments between
          events, double support): two events at once is a corner of the hybrid map;
       b. pre- vs post-collision pushoff (the class changing between EXT and TRIG/NONE): for a
          step of class EXT the time from the pushoff start to heel strike / sqrt(l/g), for
          the others the pushoff guard ``max(-(theta_s + trig), (F_i - F_p)/(m_b g))`` at
          heel strike, the amount by which pushoff misses starting before the strike;
       c. for class EXT, at the pushoff start: ``|-(theta_s + trig) - (F_i - F_p)/(m_b g)|``.
          Pushoff starts when the later of "enabled" and "F_p > F_i" is met; where both are
          met at once the start switches from one condition to the other and the map has a
          kink (its derivative in trig jumps) without any change of class.
       The margins are continuous in p and vanish on the boundaries, so the flag is False in
       a band around each boundary whose width is margin_tol / |d margin / dp|. Not a
       boundary: NONE vs TRIG. Both release the spring at heel strike and the trigger is then
       not an event, so the map is smooth across it although the class changes. Not checked:
       grazing events (the spring touching its stop at zero speed, a leg load touching zero,
       the pushoff guard touching zero inside single support rather than at the strike).
    4. EIG_DEGENERATE (only ``max_abs_eig`` and ``eigenvalues``): ``eig_margin >= eig_tol``,
       where eig_margin is the smallest distance between two eigenvalues (their derivative
       diverges at a double eigenvalue, e.g. where a complex pair turns real) or the gap
       between the largest modulus and the next that is not its conjugate (where two
       moduli cross, max |eig| has a kink).
    """
    walks = (fp.status == Status.OK) & jnp.all(infos.status == Status.OK)
    margin = jnp.min(jax.vmap(_step_margin, in_axes=(0, 0, None))(infos, records, params))
    condition = jnp.linalg.cond(jnp.eye(3) - jac)
    eig_margin = _eig_margin(eigenvalues)
    checks = [
        (~walks, Smoothness.FAILED),
        (~fp.converged, Smoothness.NOT_CONVERGED),
        (~(condition <= cond_max), Smoothness.SINGULAR),
        (~(margin >= margin_tol), Smoothness.NEAR_SWITCH),
        (~(eig_margin >= eig_tol), Smoothness.EIG_DEGENERATE),
    ]
    reason = jnp.select([c for c, _ in checks], [r for _, r in checks], Smoothness.SMOOTH).astype(jnp.int32)
    return reason, margin, condition, eig_margin


_smoothness_jit = eqx.filter_jit(smoothness)


def gait_metrics(
    params,
    q_guess,
    period: int = 1,
    config: SolverConfig = DEFAULT_CONFIG,
    tol: float = 1e-9,
    max_iter: int = 30,
    margin_tol: float = 1e-6,
    cond_max: float = 1e6,
    eig_tol: float = 1e-6,
) -> GaitMetrics:
    """Gait quantities at the period-P fixed point near ``q_guess``, differentiable in
    ``params``, with a smoothness flag.

    Args:
        params: one walker (``params.shape == ()``); batch with ``jax.vmap``.
        q_guess: Newton's start (shape (3,)); not differentiated.
        period: P, the number of steps of the orbit.
        config: solver settings (its forward-mode twin is used throughout; ``adjoint`` does
            not matter here: ``jax.grad`` works either way).
        tol, max_iter: Newton's (``gait.fixed_point``).
        margin_tol, cond_max, eig_tol: the smoothness thresholds (``smoothness``).

    Returns:
        ``GaitMetrics`` with, at q = q*(params) (``gait_fixed_point``),

            speed = mean_i d_i / T_i,  mcot = mean_i E / (m_b g d_i),
            step_length = mean_i d_i,  step_time = mean_i T_i,
            eigenvalues = eig(D_qG^P(q*(p), p)),  max_abs_eig = max |eigenvalues|,

        the means over the orbit's P steps, all differentiable in forward and reverse mode,
        and the flag (``smooth``, ``eig_smooth``, ``reason``) with its diagnostics. Where a
        step of the orbit fails (``reason`` FAILED) the values are finite placeholders and
        every derivative is zero, never NaN.

    Differentiate the fields you want and keep the flags as aux, e.g.::

        def f(th):
            m = gait_metrics(p.replace(trig=th[0], r0=th[1]), q0)
            return jnp.stack([m.speed, m.mcot]), m

        jac, m = jax.jacfwd(f, has_aux=True)(th)   # check m.smooth before using jac

    (``eig_smooth`` for max_abs_eig). Jit with ``period``, ``config`` and the tolerances
    static; vmap over parameter points and guesses.
    """
    _check_one_walker(params, q_guess, "gait_metrics")
    config = forward_config(config)
    fp = _solve(params, q_guess, period, config, tol, max_iter)
    q, jac, quantities, infos, records = _gait(params, fp.q, period, config)
    infos, records = jax.lax.stop_gradient((infos, records))
    eigenvalues = jnp.linalg.eigvals(jac)
    # One small program for the flag (thresholds as arrays: no recompile per value).
    reason, margin, condition, eig_margin = _smoothness_jit(
        fp,
        infos,
        records,
        jax.lax.stop_gradient(jac),
        jax.lax.stop_gradient(eigenvalues),
        jax.lax.stop_gradient(params),
        jnp.asarray(margin_tol, jnp.float64),
        jnp.asarray(cond_max, jnp.float64),
        jnp.asarray(eig_tol, jnp.float64),
    )
    speed, mcot, step_length, step_time = quantities
    return GaitMetrics(
        q=q,
        speed=speed,
        mcot=mcot,
        step_length=step_length,
        step_time=step_time,
        eigenvalues=eigenvalues,
        max_abs_eig=jnp.max(jnp.abs(eigenvalues)),
        pushoff_class=infos.pushoff_class,
        smooth=(reason == Smoothness.SMOOTH) | (reason == Smoothness.EIG_DEGENERATE),
        eig_smooth=reason == Smoothness.SMOOTH,
        reason=reason,
        margin=margin,
        condition=condition,
        eig_margin=eig_margin,
        converged=fp.converged,
        status=fp.status,
        residual=fp.residual,
        iterations=fp.iterations,
    )
