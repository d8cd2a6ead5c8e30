"""Attractor search from one start, fully vectorisable: walk, detect the period, refine.

The paper builds its S_1, S_2, S_4, S_8 sets this way: iterate the map from a start, see which
period the walk settles to, and measure that gait. Here every step of that is a fixed-shape
JAX computation, so ``jax.vmap(attractor)`` runs it over many parameter points at once:

1. walk ``n_iter`` steps, from both sides of Newton's period-1 fixed point near the start
   (see ``attractor``);
2. the period is the smallest P in (1, 2, 4, 8) with ``|q_{n-i} - q_{n-i-P}| <= detect_tol``
   for the last P states;
3. ``DG^P`` is the product of the map's Jacobians (forward-mode autodiff) at the last P orbit
   points, computed for the last 8 and masked, so P need not be static;
4. chord-Newton steps ``q <- q - (DG^P - I)^{-1} (G^P(q) - q)`` polish the orbit point until the
   residual is below ``tol`` (verified with P fresh steps of the map).
"""

import equinox as eqx
import jax
import jax.numpy as jnp

from .gait import PERIODS, fixed_point
from .poincare import DEFAULT_CONFIG, _step
from .simulate import simulate
from .solver import SolverConfig
from .status import Status

MAX_PERIOD = PERIODS[-1]


class Attractor(eqx.Module):
    """The gait a walk settles to (batched under vmap).

    status: ``Status.OK``, the walk's failure code, or ``Status.APERIODIC`` (it walks but
        settles to no period in (1, 2, 4, 8), or the orbit did not refine); period: P, 0 if none;
    q: the orbit point with the smallest theta_s' [theta_s', theta_n, theta_n'];
    eigenvalues, max_abs_eig: of DG^P at the orbit; residual: ``|G^P(q) - q|``;
    speed, mcot, step_length, step_time: averages over the P steps of the orbit;
    pushoff_class: the class of the step from ``q``.
    """

    status: jax.Array
    period: jax.Array
    q: jax.Array
    eigenvalues: jax.Array
    max_abs_eig: jax.Array
    residual: jax.Array
    speed: jax.Array
    mcot: jax.Array
    step_length: jax.Array
    step_time: jax.Array
    pushoff_class: jax.Array


def _walk8(q, params, config):
    """Eight steps from q: states (8, 3) after each step, infos, first failing status."""
    qs, infos = simulate(q, params, MAX_PERIOD, config)
    failed = infos.status != Status.OK
    status = jnp.where(jnp.any(failed), infos.status[jnp.argmax(failed)], Status.OK)
    return qs[1:], infos, status


def attractor(
    q0,
    params,
    n_iter: int = 120,
    detect_tol: float = 1e-4,
    tol: float = 1e-9,
    newton_steps: int = 4,
    newton_iter: int = 8,
    config: SolverConfig = DEFAULT_CONFIG,
) -> Attractor:
    """The attractor near ``q0``: walk, detect the period the walk settles to, refine it.

    Basins are small and stable gaits come with an unstable twin nearby (MODEL.md), so a
    neighbouring grid point's gait is a good Newton start but often not inside the basin.
    Newton's period-1 fixed point from ``q0`` (when it converges, else ``q0``) is therefore
    left along its least stable eigenvector both ways (1e-4): from a saddle one side leads to
    the stable gait, the other usually to a fall. The first of the two walks that settles is
    returned (a stable one first)."""
    q0 = jnp.asarray(q0, jnp.float64)
    newton = fixed_point(q0, params, 1, config, tol=tol, max_iter=newton_iter)
    centre = jnp.where(newton.converged, newton.q, q0)
    jac = jax.jacfwd(lambda q: _step(q, params, config)[0])(centre)
    values, vectors = jnp.linalg.eig(jac)
    v = jnp.real(vectors[:, jnp.argmax(jnp.abs(values))])
    v = jnp.where(jnp.all(jnp.isfinite(v)), v / jnp.maximum(jnp.linalg.norm(v), 1e-300), jnp.array([1.0, 0.0, 0.0]))
    starts = jnp.stack([centre + 1e-4 * v, centre - 1e-4 * v])
    both = jax.vmap(lambda s: _settle(s, params, n_iter, detect_tol, tol, newton_steps, config))(starts)
    ok = both.status == Status.OK
    stable = ok & (both.max_abs_eig < 1)
    pick = jnp.where(stable[0], 0, jnp.where(stable[1], 1, jnp.where(ok[0], 0, jnp.where(ok[1], 1, 0))))
    return jax.tree_util.tree_map(lambda x: x[pick], both)


def _settle(start, params, n_iter, detect_tol, tol, newton_steps, config) -> Attractor:
    """Walk from ``start``, detect the period the walk settles to, and refine that orbit."""
    qs, infos = simulate(start, params, n_iter, config)
    walked = infos.status[-1] == Status.OK
    tail = qs[-(2 * MAX_PERIOD + 1) :]  # last 17 states: q_{n-16} .. q_n
    errors = jnp.stack([jnp.max(jnp.abs(tail[-period:] - tail[-2 * period : -period])) for period in PERIODS])
    settled = errors <= detect_tol
    period = jnp.where(jnp.any(settled), jnp.asarray(PERIODS)[jnp.argmax(settled)], 0)
    safe_period = jnp.maximum(period, 1)

    # DG^P = DG(q_{n-1}) ... DG(q_{n-P}): Jacobians at the last 8 states, the older ones masked.
    jacobians = jax.vmap(jax.jacfwd(lambda q: _step(q, params, config)[0]))(tail[-MAX_PERIOD - 1 : -1])
    use = jnp.arange(MAX_PERIOD) >= MAX_PERIOD - safe_period
    product = jax.lax.fori_loop(
        0, MAX_PERIOD, lambda i, m: jnp.where(use[i], jacobians[i] @ m, m), jnp.eye(3, dtype=jnp.float64)
    )
    chord = product - jnp.eye(3)

    def residual(q):
        states, step_infos, status = _walk8(q, params, config)
        return states[safe_period - 1] - q, states, step_infos, status

    def polish(_, q):
        res, _, _, status = residual(q)
        dq = jnp.linalg.solve(chord, -res)
        return jnp.where((status == Status.OK) & jnp.all(jnp.isfinite(dq)), q + dq, q)

    start = tail[-1 - safe_period]
    q_ref = jax.lax.fori_loop(0, newton_steps, polish, start)
    res, states, step_infos, status = residual(q_ref)
    res_norm = jnp.where(status == Status.OK, jnp.max(jnp.abs(res)), jnp.inf)

    # The orbit: q_ref and the states after its first P - 1 steps; report the point with the
    # smallest theta_s' and per-step averages over the P steps.
    orbit = jnp.concatenate([q_ref[None], states[:-1]])
    in_orbit = jnp.arange(MAX_PERIOD) < safe_period
    first = jnp.argmin(jnp.where(in_orbit, orbit[:, 0], jnp.inf))

    def mean(x):
        return jnp.sum(jnp.where(in_orbit, x, 0.0)) / safe_period

    eigenvalues = jnp.linalg.eigvals(product)
    ok = walked & (period > 0) & (res_norm <= tol)
    final_status = jnp.where(~walked, infos.status[-1], jnp.where(ok, Status.OK, Status.APERIODIC))

    def keep(x):
        return jnp.where(ok, x, jnp.zeros_like(x))

    return Attractor(
        status=final_status.astype(jnp.int32),
        period=jnp.where(ok, period, 0).astype(jnp.int32),
        q=jnp.where(ok, orbit[first], jnp.where(jnp.isfinite(qs[-1]), qs[-1], 0.0)),
        eigenvalues=keep(eigenvalues),
        max_abs_eig=jnp.where(ok, jnp.max(jnp.abs(eigenvalues)), jnp.inf),
        residual=res_norm,
        speed=keep(mean(step_infos.speed)),
        mcot=keep(mean(step_infos.mcot)),
        step_length=keep(mean(step_infos.step_length)),
        step_time=keep(mean(step_infos.step_time)),
        pushoff_class=keep(step_infos.pushoff_class[first]),
    )


attractors_batch = eqx.filter_jit(
    lambda qs, params, n_iter=120, config=DEFAULT_CONFIG: jax.vmap(
        lambda q, p: attractor(q, p, n_iter=n_iter, config=config)
    )(qs, params)
)
