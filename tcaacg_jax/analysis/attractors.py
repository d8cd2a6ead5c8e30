"""Attractor search: Newton, then walks from either side of its point, period detection, polish.

The paper builds its S_1, S_2, S_4, S_8 sets this way: iterate the map from a start, see which
period the walk settles to, and measure that gait. ``attractors_batch`` does that for many
walkers at once (the steps are in its docstring), ``attractor`` for one. The search runs on the
host from the programs of ``batches`` (Newton, walks, a step and its Jacobian) and a few small
linear-algebra programs, each vmapped over fixed-size blocks, so that each stage runs only for
the walkers that need it; ``tracked_attractors`` and ``continued_attractors`` start it from a
neighbour's orbit followed in the parameters (the atlas).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..hybrid.poincare import DEFAULT_CONFIG
from ..hybrid.programs import saved
from ..hybrid.solver import SolverConfig
from ..model.status import Status
from . import batches
from .gait import PERIODS, settled_period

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
    """The attractor near ``q0`` (shape (3,)) of one walker: ``attractors_batch`` of one row.

    Basins are small and stable gaits come with an unstable twin nearby (docs/model.md, "Finding
    gaits"), so a neighbouring grid point's gait is a good Newton start but often not inside the
    basin. Newton's period-1 fixed point from ``q0`` is the attractor when it is stable;
    otherwise (or when Newton does not converge: then from ``q0``) the point is left along its
    least stable eigenvector both ways (1e-4): from a saddle one side leads to the stable gait,
    the other usually to a fall. The first of the two walks that settles is returned (a stable
    one first); where neither has settled after ``n_iter`` steps but both walk, they go on from
    where the one reported stopped for up to ``n_iter`` more. Runs on the host, composing
    compiled programs (see ``attractors_batch``): not for use inside ``jit`` or ``vmap``."""
    one = attractors_batch(
        np.asarray(q0, np.float64)[None],
        jax.tree_util.tree_map(lambda x: np.asarray(x)[None], params),
        n_iter,
        config,
        detect_tol=detect_tol,
        tol=tol,
        newton_steps=newton_steps,
        newton_iter=newton_iter,
    )
    return jax.tree_util.tree_map(lambda x: jnp.asarray(np.asarray(x)[0]), one)  # on the host: no eager gathers


def _stable_period_one(newton, info) -> Attractor:
    """Newton's point as the attractor when it is a stable period-1 gait (status OK), else
    status APERIODIC: then the walks of ``attractor`` must decide. ``info``: the step from it."""
    ok = newton.converged & (newton.max_abs_eig < 1) & (info.status == Status.OK)
    status = jnp.where(ok, Status.OK, Status.APERIODIC)
    infos = jax.tree_util.tree_map(lambda x: x[None], info)
    return _orbit_attractor(ok, status, jnp.asarray(1), newton.q, newton.eigenvalues, newton.residual, infos, 0)


@saved
@eqx.filter_jit
def _period_one_attractors(newton, infos):
    """``_stable_period_one`` per row."""
    return jax.vmap(_stable_period_one)(newton, infos)


@saved
@eqx.filter_jit
def _leave_starts(jacobians, centres):
    """The two starts ``centre +- 1e-4 v`` per row, ``v`` the unit eigenvector of ``DG(centre)``
    of the largest modulus ([1, 0, 0] where it is not finite): shape (n, 2, 3)."""

    def one(jac, centre):
        values, vectors = jnp.linalg.eig(jac)
        v = jnp.real(vectors[:, jnp.argmax(jnp.abs(values))])
        v = jnp.where(jnp.all(jnp.isfinite(v)), v / jnp.maximum(jnp.linalg.norm(v), 1e-300), jnp.array([1.0, 0.0, 0.0]))
        return jnp.stack([centre + 1e-4 * v, centre - 1e-4 * v])

    return jax.vmap(one)(jacobians, centres)


@saved
@eqx.filter_jit
def _products(jacobians, periods):
    """``DG^P = DG(rows[7]) ... DG(rows[8 - P])`` from the Jacobians at 8 rows (n, 8, 3, 3), the
    older rows masked, so that P (``periods``, (n,)) need not be static: shape (n, 3, 3)."""

    def one(jacs, period):
        use = jnp.arange(MAX_PERIOD) >= MAX_PERIOD - period
        return jax.lax.fori_loop(
            0, MAX_PERIOD, lambda i, m: jnp.where(use[i], jacs[i] @ m, m), jnp.eye(3, dtype=jnp.float64)
        )

    return jax.vmap(one)(jacobians, periods)


@saved
@eqx.filter_jit
def _chord_steps(chords, qs, residuals, move):
    """One chord-Newton step ``q - chord^{-1} residual`` per row where ``move`` and the step is
    finite, else ``q``."""
    dq = jax.vmap(jnp.linalg.solve)(chords, -residuals)
    move = move & jnp.all(jnp.isfinite(dq), axis=1)
    return jnp.where(move[:, None], qs + dq, qs)


@saved
@eqx.filter_jit
def _orbit_attractors(ok, status, period, q, product, residual, infos, first):
    """``_orbit_attractor`` per row, the eigenvalues those of ``product`` (DG^P)."""
    return jax.vmap(lambda ok, s, p, q, m, r, i, f: _orbit_attractor(ok, s, p, q, jnp.linalg.eigvals(m), r, i, f))(
        ok, status, period, q, product, residual, infos, first
    )


def _roll_rows(x, shift):
    """``jnp.roll(x[i], shift[i], axis=0)`` for each row i of ``x`` (n, 8, ...)."""
    index = (np.arange(x.shape[1])[None] - shift[:, None]) % x.shape[1]
    return np.take_along_axis(x, index.reshape(index.shape + (1,) * (x.ndim - 2)), axis=1)


def _leave(newton, qs, params, n_iter, detect_tol, tol, newton_steps, config, size) -> Attractor:
    """One round of ``attractor``'s two walks at each row (numpy leaves): from either side of
    Newton's point ``newton.q`` where it converged, else of ``qs``; the walk that settles
    reported, a stable one first. Programs run in blocks of ``size`` rows, the walks in queues
    (``batches.walks``)."""
    count = len(qs)
    centres = np.where(np.asarray(newton.converged)[:, None], np.asarray(newton.q), qs)
    jacobians = batches.jacobians(centres, params, config, size)
    starts = batches.in_blocks(_leave_starts, size, (jacobians, centres)).reshape(2 * count, 3)
    # The two walks of a walker side by side in the queue.
    both = _settle(
        starts,
        jax.tree_util.tree_map(batches.rows(np.repeat(np.arange(count), 2)), params),
        n_iter,
        detect_tol,
        tol,
        newton_steps,
        config,
        size,
    )
    both = jax.tree_util.tree_map(lambda x: x.reshape((count, 2) + x.shape[1:]), both)
    ok = both.status == Status.OK
    stable = ok & (both.max_abs_eig < 1)
    pick = np.where(stable[:, 0], 0, np.where(stable[:, 1], 1, np.where(ok[:, 0], 0, np.where(ok[:, 1], 1, 0))))
    return jax.tree_util.tree_map(lambda x: x[np.arange(count), pick], both)


def _settle(starts, params, n_iter, detect_tol, tol, newton_steps, config, size) -> Attractor:
    """Walk ``n_iter`` steps from each row of ``starts`` (n, 3), detect the period each walk
    settles to, and refine those orbits (``_refine``)."""
    count = len(starts)
    tail, infos, walk_status = batches.walks(
        starts, params, np.full(count, n_iter), np.full(count, batches.NEVER_SETTLES), config
    )
    walked = walk_status == Status.OK
    period = np.array([settled_period(t, detect_tol) if w else 0 for t, w in zip(tail, walked)], np.int64)

    # Walks that did not settle are reported as they stopped: nothing of the refinement is used.
    orbit = np.zeros((count, MAX_PERIOD, 3))
    orbit_infos = jax.tree_util.tree_map(lambda x: np.zeros_like(x[:, :MAX_PERIOD]), infos)
    product = np.zeros((count, 3, 3))
    res_norm = np.full(count, np.inf)
    refine = np.flatnonzero(period > 0)
    if len(refine):
        parts = _refine(
            tail[refine],
            period[refine],
            jax.tree_util.tree_map(batches.rows(refine), params),
            newton_steps,
            config,
            size,
        )
        batches.assign((orbit, orbit_infos, product, res_norm), refine, parts)

    # Report the orbit point with the smallest theta_s' and per-step averages over the P steps.
    in_orbit = np.arange(MAX_PERIOD)[None] < np.maximum(period, 1)[:, None]
    first = np.argmin(np.where(in_orbit, orbit[:, :, 0], np.inf), axis=1)
    ok = (period > 0) & (res_norm <= tol)
    status = np.where(~walked, walk_status, np.where(ok, Status.OK, Status.APERIODIC))
    last = tail[:, -1]
    q = np.where(ok[:, None], orbit[np.arange(count), first], np.where(np.isfinite(last), last, 0.0))
    batched = (ok, status, period, q, product, res_norm, orbit_infos, first)
    return batches.in_blocks(_orbit_attractors, size, batched)


def _refine(tail, period, params, newton_steps, config, size):
    """The period-P orbits (``period`` (n,)) that the walks ``tail`` (n, TAIL, 3) settled to,
    polished by chord-Newton: ``q <- q - (DG^P - I)^{-1} (G^P(q) - q)`` with ``DG^P`` the product
    of the Jacobians at the walk's last P states, ``newton_steps`` times, each residual measured
    by P fresh steps of the map. Returns ``(orbit (n, 8, 3), infos (n, 8), DG^P at the polished
    orbit (n, 3, 3), residual max-norm (n,), inf where its steps fail)``; ``orbit`` holds the
    polished point and the states after its first P - 1 steps."""
    count = len(tail)

    def product_at(rows):
        # DG at the last P of each orbit's 8 rows only: the masked product passes over the others.
        orbit, row = np.nonzero(np.arange(MAX_PERIOD)[None] >= MAX_PERIOD - period[:, None])
        jacobians = np.zeros((count, MAX_PERIOD, 3, 3))
        jacobians[orbit, row] = batches.jacobians(
            rows[orbit, row], jax.tree_util.tree_map(batches.rows(orbit), params), config, size
        )
        return batches.in_blocks(_products, size, (jacobians, period))

    rows = tail[:, -MAX_PERIOD - 1 : -1]
    chords = product_at(rows) - np.eye(3)
    q = tail[np.arange(count), -1 - period]
    for i in range(newton_steps + 1):  # the last pass only measures
        states, infos, status = batches.walks(q, params, period, np.full(count, batches.NEVER_SETTLES), config)
        states = states[:, -MAX_PERIOD:]  # the 8 states of a walk of P <= 8 steps, q repeated before them
        residuals = states[:, -1] - q
        if i < newton_steps:
            q = batches.in_blocks(_chord_steps, size, (chords, q, residuals, status == Status.OK))
    walks = status == Status.OK
    orbit = np.concatenate([q[:, None], _roll_rows(states, period)[:, : MAX_PERIOD - 1]], axis=1)
    # DG^P again at the polished orbit, for its eigenvalues: the walk settled only to
    # ``detect_tol`` (|lambda| was 2.5e-4 off at r0 0.067, trig -0.54).
    rows = np.where(walks[:, None, None], _roll_rows(orbit, MAX_PERIOD - period), rows)
    res_norm = np.where(walks, np.max(np.abs(residuals), axis=1), np.inf)
    infos = jax.tree_util.tree_map(lambda x: x[:, :MAX_PERIOD], infos)
    return orbit, infos, product_at(rows), res_norm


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
    """The attractor (``attractor``) at every row of ``qs`` (n, 3) for the walkers ``params``
    (batch shape (n,)), as numpy-backed JAX arrays.

    1. Newton for period 1 (``newton_iter`` iterations); where it gives a stable gait, that is
       the attractor.
    2. The rest (unstable or no fixed point, falls, period > 1) are left from either side of
       Newton's point (or of their start, where Newton did not converge) along the least stable
       eigenvector of ``DG``, and walk ``n_iter`` steps, ordered by Newton's residual so that
       walkers likely to fall share a block: once every walk of a block has failed, it stops.
    3. A walk's period is the smallest P in (1, 2, 4, 8) with ``|q_{n-i} - q_{n-i-P}| <=
       detect_tol`` for its last P states; ``DG^P`` is the product of the Jacobians (forward
       mode) at those states, and chord-Newton steps ``q <- q - (DG^P - I)^{-1} (G^P(q) - q)``
       polish the orbit point ``newton_steps`` times (the residual measured with P fresh steps
       of the map); the orbit is a gait (status OK) when that residual is below ``tol``, and its
       eigenvalues are those of ``DG^P`` computed again at the polished orbit.
    4. Walkers whose two walks both walk but neither settled walk on, from where the one
       reported stopped, gathered into blocks of their own (no walker that settled waits).
    Vmapped code runs in lockstep, so each stage runs only where it is needed (a Newton pass
    only for the iterations still running, the polish only for the walks that settled), in
    vmapped blocks of ``sub_batch`` rows (the last block padded; the walks, two per walker, in
    queues whose lanes take the next walk as one ends, ``batches.walks``): one compiled shape of
    each program serves every batch size."""
    qs = np.asarray(qs, np.float64)
    newton, infos = batches.newton(qs, params, config, tol, newton_iter, sub_batch)
    result = batches.in_blocks(_period_one_attractors, sub_batch, (newton, infos))

    def leave(rows, newton, starts, only_ok=False):
        if not len(rows):
            return
        take = batches.rows(rows)
        out = _leave(
            *jax.tree_util.tree_map(take, (newton, starts, params)),
            n_iter,
            detect_tol,
            tol,
            newton_steps,
            config,
            sub_batch,
        )
        keep = out.status == Status.OK if only_ok else np.ones(len(rows), bool)
        batches.assign(result, rows[keep], jax.tree_util.tree_map(lambda x: x[keep], out))

    rest = np.flatnonzero(result.status != Status.OK)
    leave(rest[np.argsort(newton.residual[rest], kind="stable")], newton, qs)
    # The second round, from where the walks stopped: no Newton point to leave.
    again = rest[result.status[rest] == Status.APERIODIC]
    leave(again, eqx.tree_at(lambda n: n.converged, newton, np.zeros_like(newton.converged)), result.q, only_ok=True)
    return jax.tree_util.tree_map(jnp.asarray, result)


@saved
@eqx.filter_jit
def _track_batch(qs, p_src, p_tgt, n, period, config, lanes):
    """``continuation.track_queue`` of the first ``n`` rows, each arrival's attractor. ``period``
    is traced (the orbits' rows ``MAX_PERIOD``, those from the period on zero): one program for
    every period, where a static period compiled one each (44-75 s on one core)."""
    from .continuation import track_queue

    def attractor_at(c):
        eigenvalues = jnp.linalg.eigvals(c.jacobian[:, :3] + jnp.eye(3))
        first = jnp.argmin(jnp.where(jnp.arange(MAX_PERIOD) < period, c.orbit[:, 0], jnp.inf))
        # An orbit that has collapsed onto half its period is left to the walks, which report
        # it with the period (and the eigenvalues of DG^P) it has.
        collapsed = (period > 1) & (jnp.max(jnp.abs(c.orbit[period // 2] - c.orbit[0])) < 1e-7)
        ok = c.converged & (jnp.max(jnp.abs(eigenvalues)) < 1) & ~collapsed
        status = jnp.where(ok, Status.OK, Status.APERIODIC)
        return _orbit_attractor(ok, status, period, c.orbit[first], eigenvalues, c.residual, c.infos, first)

    c = track_queue(qs, p_src, p_tgt, n, period, config, lanes, length=MAX_PERIOD)
    return c.converged, c.x[:, :3], jax.vmap(attractor_at)(c)


def tracked_attractors(
    qs, periods, p_src, p_tgt, config: SolverConfig = DEFAULT_CONFIG, lanes: int = 8, queue: int = 128
) -> tuple[Attractor, np.ndarray]:
    """Step 1 of ``continued_attractors``: the neighbour's orbit followed to each target.

    Returns ``(found, starts)``, numpy arrays: ``found`` the attractor where the orbit arrived
    stable (status OK), else status ``APERIODIC``; ``starts`` (n, 3) the state step 2 walks from,
    the tracked state where tracking arrived, else ``qs``. Per period, queues of at most
    ``queue`` orbits tracked ``lanes`` at a time (``continuation.track_queue``; the queue padded
    to ``queue`` rows and the period traced, so one program serves every group size and period).
    8 lanes, not 16: most queues of a wave hold few orbits (on the paper's 161 x 91 grid 16 lanes
    were 55 % busy, 14 % for period 8), and the paper-grid atlas tracked in 0.73x the time, its
    results equal bit for bit (docs/performance.md, "Atlas throughput")."""
    qs = np.asarray(qs, np.float64)
    periods = np.asarray(periods)
    found, starts = None, qs.copy()
    for period in np.unique(periods):
        index = np.flatnonzero(periods == period)
        take = batches.rows(index)
        batched = (qs[index], jax.tree_util.tree_map(take, p_src), jax.tree_util.tree_map(take, p_tgt))
        # the period traced too: one program for every group size and period
        arrived, q_end, block = batches.in_queues(
            _track_batch, queue, batched, jnp.asarray(period, jnp.int32), config, lanes
        )
        if found is None:
            found = jax.tree_util.tree_map(lambda x: np.zeros((len(qs),) + x.shape[1:], x.dtype), block)
        batches.assign(found, index, block)
        starts[index[arrived]] = q_end[arrived]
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
    Tracking runs in queues, one period each (``tracked_attractors``), the walks in vmapped blocks of
    ``sub_batch``, as ``attractors_batch``. (The atlas runs the
    two steps as separate tasks, so that the walks of a whole wave share blocks.)"""
    result, starts = tracked_attractors(qs, periods, p_src, p_tgt, config)
    rest = np.flatnonzero(result.status != Status.OK)
    if len(rest):
        take = batches.rows(rest)
        walked = attractors_batch(
            jnp.asarray(starts[rest]), jax.tree_util.tree_map(take, p_tgt), n_iter, config, sub_batch=sub_batch
        )
        batches.assign(result, rest, walked)
    return jax.tree_util.tree_map(jnp.asarray, result)
