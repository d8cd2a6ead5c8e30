"""Attractor search from one start, fully vectorisable: walk, detect the period, refine.

The paper builds its S_1, S_2, S_4, S_8 sets this way: iterate the map from a start, see which
period the walk settles to, and measure that gait. Here every step of that is a fixed-shape
JAX computation, so ``jax.vmap(attractor)`` runs it over many parameter points at once:

1. walk ``n_iter`` steps, from both sides of Newton's period-1 fixed point near the start
   (see ``attractor``), and once more from where a walk stopped that still walks but has not
   settled;
2. the period is the smallest P in (1, 2, 4, 8) with ``|q_{n-i} - q_{n-i-P}| <= detect_tol``
   for the last P states;
3. ``DG^P`` is the product of the map's Jacobians (forward-mode autodiff) at the last P states
   of the walk, computed for the last 8 and masked, so P need not be static;
4. chord-Newton steps ``q <- q - (DG^P - I)^{-1} (G^P(q) - q)`` polish the orbit point until the
   residual is below ``tol`` (verified with P fresh steps of the map);
5. the eigenvalues are those of ``DG^P`` computed again at the polished orbit.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from equinox.internal import unvmap_any

from ..hybrid.blocks import blocks
from ..hybrid.poincare import DEFAULT_CONFIG, step
from ..hybrid.programs import saved
from ..hybrid.solver import SolverConfig
from ..model.status import Status
from .gait import PERIODS, fixed_point, walk_tail

MAX_PERIOD = PERIODS[-1]


class Attractor(eqx.Module):
    """The gait a walk settles to (batched under vmap).

    status: ``Status.OK``, the walk's failure code, or ``Status.APERIODIC`` (it walks but
        settles to no period in (1, 2, 4, 8), or the orbit did not refine); period: P, 0 if none;
    q: the orbit point with the smallest theta_s' [theta_s', theta_n, theta_n'];
    eigenvalues, max_abs_eig: of DG^P at the orbit; residual: ``|G^P(q) - q|``;
    speed, mcot, step_length, step_time, impact_loss, energy_in: averages over the P steps of
        the orbit (``StepInfo``'s units);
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
    impact_loss: jax.Array
    energy_in: jax.Array
    pushoff_class: jax.Array


MEASURES = ("speed", "mcot", "step_length", "step_time", "impact_loss", "energy_in")  # averaged over the orbit


def _orbit_attractor(ok, status, period, q, eigenvalues, residual, infos, first) -> Attractor:
    """The Attractor of an orbit (or its failure, where ``ok`` is False: measures zeroed).

    infos: ``StepInfo`` stacked over the orbit's steps (rows, the first ``period`` used);
    first: the row of the reported orbit point ``q``."""
    in_orbit = jnp.arange(infos.speed.shape[0]) < jnp.maximum(period, 1)

    def keep(x):
        return jnp.where(ok, x, jnp.zeros_like(x))

    def mean(x):
        return keep(jnp.sum(jnp.where(in_orbit, x, 0.0)) / jnp.maximum(period, 1))

    return Attractor(
        status=status.astype(jnp.int32),
        period=jnp.where(ok, period, 0).astype(jnp.int32),
        q=q,
        eigenvalues=keep(eigenvalues),
        max_abs_eig=jnp.where(ok, jnp.max(jnp.abs(eigenvalues)), jnp.inf),
        residual=residual,
        pushoff_class=keep(infos.pushoff_class[first]),
        **{name: mean(getattr(infos, name)) for name in MEASURES},
    )


@saved
@eqx.filter_jit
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

    Basins are small and stable gaits come with an unstable twin nearby (docs/model.md, "Finding gaits"), so a
    neighbouring grid point's gait is a good Newton start but often not inside the basin.
    Newton's period-1 fixed point from ``q0`` (when it converges, else ``q0``) is therefore
    left along its least stable eigenvector both ways (1e-4): from a saddle one side leads to
    the stable gait, the other usually to a fall. The first of the two walks that settles is
    returned (a stable one first); where neither has settled after ``n_iter`` steps but both
    walk, they go on for up to ``n_iter`` more. Jitted: called eagerly, its loops would compile at every call."""
    q0 = jnp.asarray(q0, jnp.float64)
    newton = fixed_point(q0, params, 1, config, tol=tol, max_iter=newton_iter)
    return _leave(newton, q0, params, n_iter, detect_tol, tol, newton_steps, config)


def _leave(newton, q0, params, n_iter, detect_tol, tol, newton_steps, config, rounds: int = 2) -> Attractor:
    """The two walks of ``attractor`` from either side of Newton's point ``newton``; where
    neither settles within ``n_iter`` steps but both still walk (``APERIODIC``: near a period
    doubling |lambda| is close to 1 and a walk settles slowly), the two walks again, from where
    the one reported stopped, up to ``rounds`` rounds in all. The code stays ``APERIODIC``
    unless a later round finds a gait."""

    def walks(centre):
        jac = jax.jacfwd(lambda q: step(q, params, config)[0])(centre)
        values, vectors = jnp.linalg.eig(jac)
        v = jnp.real(vectors[:, jnp.argmax(jnp.abs(values))])
        v = jnp.where(jnp.all(jnp.isfinite(v)), v / jnp.maximum(jnp.linalg.norm(v), 1e-300), jnp.array([1.0, 0.0, 0.0]))
        starts = jnp.stack([centre + 1e-4 * v, centre - 1e-4 * v])
        both = jax.vmap(lambda s: _settle(s, params, n_iter, detect_tol, tol, newton_steps, config))(starts)
        ok = both.status == Status.OK
        stable = ok & (both.max_abs_eig < 1)
        pick = jnp.where(stable[0], 0, jnp.where(stable[1], 1, jnp.where(ok[0], 0, jnp.where(ok[1], 1, 0))))
        return jax.tree_util.tree_map(lambda x: x[pick], both)

    def walk_on(carry):
        rounds, found = carry
        again = walks(jnp.where(rounds == 0, jnp.where(newton.converged, newton.q, q0), found.q))
        take = (rounds == 0) | (again.status == Status.OK)
        return rounds + 1, jax.tree_util.tree_map(lambda a, b: jnp.where(take, a, b), again, found)

    # One copy of the walks in the compiled program; under vmap the loop runs a second round
    # only for a batch that holds an unsettled walker.
    blank = jax.tree_util.tree_map(lambda s: jnp.zeros(s.shape, s.dtype), jax.eval_shape(walks, q0))
    unsettled = lambda carry: (carry[0] == 0) | ((carry[0] < rounds) & (carry[1].status == Status.APERIODIC))  # noqa: E731
    return jax.lax.while_loop(unsettled, walk_on, (0, blank))[1]


def _stable_period_one(newton, params, config) -> Attractor:
    """Newton's point as the attractor when it is a stable period-1 gait (status OK), else
    status APERIODIC: then the walks of ``attractor`` must decide."""
    _, info, _ = step(newton.q, params, config)
    ok = newton.converged & (newton.max_abs_eig < 1) & (info.status == Status.OK)
    status = jnp.where(ok, Status.OK, Status.APERIODIC)
    infos = jax.tree_util.tree_map(lambda x: x[None], info)
    return _orbit_attractor(ok, status, jnp.asarray(1), newton.q, newton.eigenvalues, newton.residual, infos, 0)


def _settle(start, params, n_iter, detect_tol, tol, newton_steps, config) -> Attractor:
    """Walk from ``start``, detect the period the walk settles to, and refine that orbit."""
    tail, _, walk_status = walk_tail(start, params, n_iter, config, 2 * MAX_PERIOD + 1)  # q_{n-16} .. q_n
    walked = walk_status == Status.OK
    errors = jnp.stack([jnp.max(jnp.abs(tail[-period:] - tail[-2 * period : -period])) for period in PERIODS])
    settled = errors <= detect_tol
    period = jnp.where(walked & jnp.any(settled), jnp.asarray(PERIODS)[jnp.argmax(settled)], 0)
    safe_period = jnp.maximum(period, 1)

    def refine(_):
        def product_at(rows):
            # DG^P = DG(rows[7]) ... DG(rows[8 - P]): Jacobians at 8 states, the older masked.
            jacobians = jax.vmap(jax.jacfwd(lambda q: step(q, params, config)[0]))(rows)
            use = jnp.arange(MAX_PERIOD) >= MAX_PERIOD - safe_period
            return jax.lax.fori_loop(
                0, MAX_PERIOD, lambda i, m: jnp.where(use[i], jacobians[i] @ m, m), jnp.eye(3, dtype=jnp.float64)
            )

        def residual(q):
            states, step_infos, status = walk_tail(q, params, safe_period, config, MAX_PERIOD)
            return states[-1] - q, states, step_infos, status

        def polish(chord):
            def one(i, carry):
                # One residual per pass, the last pass only measuring: one copy of the orbit's
                # steps in the compiled program instead of two.
                q = carry[0]
                res, states, step_infos, status = residual(q)
                dq = jnp.linalg.solve(chord, -res)
                move = (i < newton_steps) & (status == Status.OK) & jnp.all(jnp.isfinite(dq))
                return jnp.where(move, q + dq, q), res, states, step_infos, status

            start = tail[-1 - safe_period]
            zeros = jax.tree_util.tree_map(lambda s: jnp.zeros(s.shape, s.dtype), jax.eval_shape(residual, start))
            return jax.lax.fori_loop(0, newton_steps + 1, one, (start, *zeros))

        def orbit_rows(polished):
            # The orbit: q_ref and the states after its first P - 1 steps (``states`` holds the
            # last 8 states of the P steps, so the orbit's rows end at index 8 - 1 - 1).
            q_ref, _, states, _, _ = polished
            return jnp.concatenate([q_ref[None], jnp.roll(states, safe_period, axis=0)[: MAX_PERIOD - 1]])

        def one_round(r, carry):
            # Round 0: the Jacobians at the walk's last P states, the chord of the polish;
            # round 1: at the polished orbit, for its eigenvalues (the walk settled only to
            # ``detect_tol``: |lambda| was 2.5e-4 off at r0 0.067, trig -0.54). One copy of each
            # in the program; ``polished[4]`` is the status of its orbit.
            rows, polished, _ = carry
            product = product_at(rows)
            polished = jax.lax.cond(r == 0, lambda: polish(product - jnp.eye(3)), lambda: polished)
            walks = polished[4] == Status.OK
            # The orbit's P points in the rows the mask uses (the last P), oldest first.
            rows = jnp.where(walks, jnp.roll(orbit_rows(polished), MAX_PERIOD - safe_period, axis=0), rows)
            return rows, polished, product

        first_rows = tail[-MAX_PERIOD - 1 : -1]
        zeros = jax.tree_util.tree_map(
            lambda s: jnp.zeros(s.shape, s.dtype), jax.eval_shape(polish, jnp.eye(3, dtype=jnp.float64))
        )
        _, polished, product = jax.lax.fori_loop(0, 2, one_round, (first_rows, zeros, jnp.eye(3, dtype=jnp.float64)))
        q_ref, res, _, step_infos, status = polished
        res_norm = jnp.where(status == Status.OK, jnp.max(jnp.abs(res)), jnp.inf)
        return q_ref, res_norm, orbit_rows(polished), step_infos, product

    def skip(_):
        shapes = jax.eval_shape(refine, None)
        return jax.tree_util.tree_map(lambda s: jnp.zeros(s.shape, s.dtype), shapes)

    # Under vmap a cond runs both branches, unless no walker of the batch needs refining.
    q_ref, res_norm, orbit, step_infos, product = jax.lax.cond(unvmap_any(period > 0), refine, skip, None)
    res_norm = jnp.where(period > 0, res_norm, jnp.inf)

    # Report the orbit point with the smallest theta_s' and per-step averages over the P steps.
    in_orbit = jnp.arange(MAX_PERIOD) < safe_period
    first = jnp.argmin(jnp.where(in_orbit, orbit[:, 0], jnp.inf))
    ok = (period > 0) & (res_norm <= tol)
    status = jnp.where(~walked, walk_status, jnp.where(ok, Status.OK, Status.APERIODIC))
    q = jnp.where(ok, orbit[first], jnp.where(jnp.isfinite(tail[-1]), tail[-1], 0.0))
    return _orbit_attractor(ok, status, period, q, jnp.linalg.eigvals(product), res_norm, step_infos, first)


def _rows(index):
    """Take the rows ``index`` of an array, on the host (for ``jax.tree_util.tree_map`` over a
    batch): an eager gather of a JAX array is compiled anew for every batch size, and a wave's
    batch sizes differ (3 s of an in-process 41 x 23 atlas's 58 s)."""
    return lambda x: np.asarray(x)[index]


@saved
@eqx.filter_jit
def _newton_batch(qs, params, config, tol, newton_iter):
    def one(q, p):
        newton = fixed_point(q, p, 1, config, tol=tol, max_iter=newton_iter)
        return newton, _stable_period_one(newton, p, config)

    return jax.vmap(one)(qs, params)


@saved
@eqx.filter_jit
def _leave_batch(newton, qs, params, n_iter, detect_tol, tol, newton_steps, config):
    """One round of ``_leave``'s walks per walker (``attractors_batch`` runs the second)."""
    return jax.vmap(lambda n, q, p: _leave(n, q, p, n_iter, detect_tol, tol, newton_steps, config, rounds=1))(
        newton, qs, params
    )


def attractors_batch(
    qs,
    params,
    n_iter: int = 120,
    config: SolverConfig = DEFAULT_CONFIG,
    sub_batch: int = 32,
    detect_tol: float = 1e-4,
    tol: float = 1e-9,
    newton_steps: int = 4,
    newton_iter: int = 8,
) -> Attractor:
    """``attractor`` at every row of ``qs`` (n, 3) for the walkers ``params`` (batch shape
    (n,)); equal to ``jax.vmap(attractor)`` but about twice as fast on an atlas.

    Vmapped code runs in lockstep, so the costly walks are only done where they are needed:
    first Newton for period 1; where it gives a stable gait, that is the attractor. The rest
    (unstable or no fixed point, falls, period > 1) walk, ordered by Newton's residual so that
    walkers likely to fall share a block: once every walker of a block has failed, its walks
    stop. Those that still walk but have not settled walk on from where they stopped (the second
    round of ``attractor``'s walks), gathered into blocks of their own. Every stage runs in
    vmapped blocks of ``sub_batch`` points (the last one padded), so two compiled programs serve
    every batch size."""
    qs = np.asarray(qs, np.float64)

    def store(result, block, out):
        for name in Attractor.__dataclass_fields__:
            getattr(result, name)[block] = np.asarray(getattr(out, name))[: len(block)]

    newton, result = None, None
    for block, padded in blocks(np.arange(len(qs)), sub_batch):
        take = _rows(padded)
        n, first = _newton_batch(qs[padded], jax.tree_util.tree_map(take, params), config, tol, newton_iter)
        if result is None:
            shape = lambda x: np.zeros((len(qs),) + x.shape[1:], x.dtype)  # noqa: E731
            newton, result = jax.tree_util.tree_map(shape, n), jax.tree_util.tree_map(shape, first)
        store(result, block, first)
        for name in type(n).__dataclass_fields__:
            getattr(newton, name)[block] = np.asarray(getattr(n, name))[: len(block)]

    def leave(rows, newton, starts, only_ok=False):
        for block, padded in blocks(rows, sub_batch):
            take = _rows(padded)
            args = (jax.tree_util.tree_map(take, newton), starts[padded], jax.tree_util.tree_map(take, params))
            out = _leave_batch(*args, n_iter, detect_tol, tol, newton_steps, config)
            keep = np.asarray(out.status)[: len(block)] == Status.OK if only_ok else np.ones(len(block), bool)
            store(result, block[keep], jax.tree_util.tree_map(lambda x: np.asarray(x)[: len(block)][keep], out))

    rest = np.flatnonzero(result.status != Status.OK)
    leave(rest[np.argsort(newton.residual[rest], kind="stable")], newton, qs)
    # ``_leave``'s second round, gathered into blocks of its own so that no walker that settled
    # waits for those that did not: from where they stopped, no Newton point to leave.
    again = rest[result.status[rest] == Status.APERIODIC]
    leave(again, eqx.tree_at(lambda n: n.converged, newton, np.zeros_like(newton.converged)), result.q, only_ok=True)
    return jax.tree_util.tree_map(jnp.asarray, result)


@saved
@eqx.filter_jit
def _track_batch(qs, p_src, p_tgt, n, period, config, lanes):
    """``continuation.track_queue`` of the first ``n`` rows, each arrival's attractor."""
    from .continuation import track_queue

    def attractor_at(c):
        eigenvalues = jnp.linalg.eigvals(c.jacobian[:, :3] + jnp.eye(3))
        first = jnp.argmin(c.orbit[:, 0])
        # An orbit that has collapsed onto half its period is left to the walks, which report
        # it with the period (and the eigenvalues of DG^P) it has.
        collapsed = (period > 1) and jnp.max(jnp.abs(c.orbit[period // 2] - c.orbit[0])) < 1e-7
        ok = c.converged & (jnp.max(jnp.abs(eigenvalues)) < 1) & ~collapsed
        status = jnp.where(ok, Status.OK, Status.APERIODIC)
        return _orbit_attractor(
            ok, status, jnp.asarray(period), c.orbit[first], eigenvalues, c.residual, c.infos, first
        )

    c = track_queue(qs, p_src, p_tgt, n, period, config, lanes)
    return c.converged, c.x[:, :3], jax.vmap(attractor_at)(c)


def tracked_attractors(
    qs, periods, p_src, p_tgt, config: SolverConfig = DEFAULT_CONFIG, lanes: int = 16, queue: int = 128
) -> tuple[Attractor, np.ndarray]:
    """Step 1 of ``continued_attractors``: the neighbour's orbit followed to each target.

    Returns ``(found, starts)``, numpy arrays: ``found`` the attractor where the orbit arrived
    stable (status OK), else status ``APERIODIC``; ``starts`` (n, 3) the state step 2 walks from,
    the tracked state where tracking arrived, else ``qs``. Per period, queues of at most
    ``queue`` orbits tracked ``lanes`` at a time (``continuation.track_queue``; the queue padded
    to ``queue`` rows, so one program per period serves every group size)."""
    qs = np.asarray(qs, np.float64)
    periods = np.asarray(periods)
    n = len(qs)
    found, starts = None, qs.copy()
    for period in np.unique(periods):
        index = np.flatnonzero(periods == period)
        for rows, padded in blocks(index, queue):
            take = _rows(padded)
            arrived, q_end, block = _track_batch(
                jnp.asarray(qs[padded]),
                jax.tree_util.tree_map(take, p_src),
                jax.tree_util.tree_map(take, p_tgt),
                jnp.asarray(len(rows)),  # traced: one program for every group size
                int(period),
                config,
                lanes,
            )
            if found is None:
                found = jax.tree_util.tree_map(lambda x: np.zeros((n,) + x.shape[1:], x.dtype), block)
            for name in Attractor.__dataclass_fields__:
                getattr(found, name)[rows] = np.asarray(getattr(block, name))[: len(rows)]
            arrived = np.asarray(arrived)[: len(rows)]
            starts[rows[arrived]] = np.asarray(q_end)[: len(rows)][arrived]
    return found, starts


def continued_attractors(
    qs, periods, p_src, p_tgt, n_iter: int = 120, config: SolverConfig = DEFAULT_CONFIG, sub_batch: int = 32
) -> Attractor:
    """The attractor at each walker of ``p_tgt`` (batch shape (n,)), continued from the solved
    neighbour ``p_src`` whose period-``periods[i]`` orbit passes through ``qs[i]``.

    1. The neighbour's orbit is followed to the target by ``continuation.track`` (adaptive
       sub-steps in the parameter, Newton on G^P at each): where it arrives stable, that is
       the attractor (the same branch, so a gait is never lost to a jump). ``tracked_attractors``.
    2. Elsewhere (the orbit lost stability on the way, e.g. in a period-doubling band, or it
       could not be followed: a fold, a failure boundary) ``attractors_batch`` runs from the
       tracked state where tracking arrived, else from the neighbour's state: Newton for
       period 1, then the walks from either side of it that settle to the new attractor
       (period 2P past a doubling) — a failed start is never used.
    Tracking runs in queues per period (``tracked_attractors``), the walks in vmapped blocks of
    ``sub_batch``, as ``attractors_batch``. (The atlas runs the
    two steps as separate tasks, so that the walks of a whole wave share blocks.)"""
    result, starts = tracked_attractors(qs, periods, p_src, p_tgt, config)
    rest = np.flatnonzero(result.status != Status.OK)
    if len(rest):
        take = _rows(rest)
        walked = attractors_batch(
            jnp.asarray(starts[rest]), jax.tree_util.tree_map(take, p_tgt), n_iter, config, sub_batch=sub_batch
        )
        for name in Attractor.__dataclass_fields__:
            getattr(result, name)[rest] = np.asarray(getattr(walked, name))
    return jax.tree_util.tree_map(jnp.asarray, result)
