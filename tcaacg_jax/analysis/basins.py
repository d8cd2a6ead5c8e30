"""Basins of attraction along each Poincare coordinate (paper Fig. 5), and 2-D basin slices.

For a stable orbit point ``q*`` of period P (``attractor``, the atlas) and a coordinate
``i`` of ``q = [theta_s', theta_n, theta_n']``, the walker is started from

    q*(delta) = q* + delta e_i,   delta_k = h_i (k - m),  k = 0 .. n - 1,  n = 2 m + 1,

a uniform grid over ``[-w_i, w_i]`` of spacing ``h_i = w_i / m`` that holds ``delta = 0``
exactly. Each start walks (``poincare.step``) until it

* fails: the step's nonzero ``Status`` code (a fall, ``invalid_state`` off the section, ...);
* returns: ``min_p |q_k - o_p|_inf <= tol`` after some step ``k >= 1``, ``o_p`` the P orbit
  points of ``q*`` (precomputed with P - 1 map steps); code ``RETURNED`` = 0;
* or has done ``n_steps`` steps without either: code ``NOT_BACK`` = -1 (still walking, towards
  another gait or slowly).

The basin length along ``i`` is the measure of the returning perturbations,

    L_i = h_i * #{k : code_ik = RETURNED},

a Riemann sum of the basin's indicator (the basin need not be an interval: every returning
delta counts). The paper reports ``L * [5.75, 7.35, 0.195]`` (``SCALE``), which brings the
three coordinates to about one.

Every walk stops when it fails or returns; batches (``basins_batch``, ``basin_slice``) are
flattened to a queue of walks, walked ``block`` at a time, a lane whose walk is decided taking
the next (``hybrid.blocks.lane_pool``), so one compiled program serves every batch size. Units: rad and
rad/s in the walker's units (SI for the spring walker).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..hybrid.blocks import while_pool
from ..hybrid.poincare import DEFAULT_CONFIG, step
from ..hybrid.programs import saved
from ..hybrid.solver import SolverConfig
from ..model.params import Params
from ..model.status import Status
from .atlas import FIELDS, dataset_statics, stable_mask
from .attractors import MAX_PERIOD
from .batches import in_blocks, in_queues, rows
from .gait import walk_tail

COORDS = ("theta_s_dot", "theta_n", "theta_n_dot")
SCALE = np.array([5.75, 7.35, 0.195])  # the paper's scaling of the three basin lengths
VARIABLES = ("basin_dtheta_s", "basin_theta_n", "basin_dtheta_n")  # the atlas variables, per coordinate
RETURNED = 0  # outcome code: back on the orbit (within tol)
NOT_BACK = -1  # outcome code: still walking after n_steps, not back
# Defaults, from a survey of 42 stable gaits of the k = 100 atlas (n = 61, 300 steps): the
# returning perturbations lay within [-0.04, 0.12] rad/s, [-0.015, 0.008] rad, [-6.4, 0.27] rad/s,
# and both ends of these ranges failed at every gait. Walks from |lambda_max| < 0.9 gaits came
# back within 50 steps; n_steps = 200 decides gaits with |lambda_max| below about 0.97.
DEFAULT_HALF_WIDTH = (0.15, 0.025, 8.0)  # [rad/s, rad, rad/s]
DEFAULT_N = 25
DEFAULT_N_STEPS = 200
DEFAULT_TOL = 1e-4  # [rad, rad/s], inf-norm distance to the orbit
# Walks walked at once (lanes), in queues of ``QUEUE``: a lane whose walk is decided takes the next
# (``hybrid.blocks.lane_pool``). Most walks return or fall within a few steps; vmapped blocks ran
# until their slowest walk was decided (on 8 stable gaits of the paper-grid atlas, 600 walks, one
# core, benchmarks/bench_basins.py: blocks of 16 ran 408 walks/s, of 32 320, of 64 219).
DEFAULT_BLOCK = 16
QUEUE = 256


class Basin(eqx.Module):
    """Basins along the three coordinates of one or more orbits (leading batch dims ``...``).

    lengths: ``L_i`` (..., 3) [rad/s, rad, rad/s]; scaled: ``L_i * SCALE_i`` (..., 3);
    deltas: the perturbations (..., 3, n); codes: outcome per perturbation (..., 3, n):
        ``RETURNED`` (0), ``NOT_BACK`` (-1) or the failing step's ``Status`` code (> 0);
    steps: map steps each walk took (..., 3, n).
    """

    lengths: jax.Array
    scaled: jax.Array
    deltas: jax.Array
    codes: jax.Array
    steps: jax.Array


def perturbations(half_width=DEFAULT_HALF_WIDTH, n: int = DEFAULT_N) -> np.ndarray:
    """The perturbation grids ``delta_ik = w_i (k - m) / m`` (3, n), ``n = 2m + 1`` odd (so
    that ``delta = 0`` is on every grid, exactly)."""
    if n < 3 or n % 2 == 0:
        raise ValueError(f"n must be odd and >= 3 (so that the grid holds delta = 0), got {n}")
    half_width = np.broadcast_to(np.asarray(half_width, np.float64), (3,))
    if not np.all(half_width > 0):
        raise ValueError(f"half_width must be > 0 along every coordinate, got {half_width}")
    m = n // 2
    return half_width[:, None] * (np.arange(n) - m) / m


def _orbit(q_star, period, params, config):
    """The P orbit points of ``q*`` as ``MAX_PERIOD`` rows (P - 1 steps of ``gait.walk_tail``;
    the rows before the first hold ``q*`` again)."""
    states, _, _ = walk_tail(q_star, params, jnp.maximum(period, 1) - 1, config, MAX_PERIOD)
    return states


def _return_start(q0):
    """A return walk from ``q0``, no step taken: ``(steps, state, code)``."""
    return jnp.asarray(0, jnp.int32), jnp.asarray(q0, jnp.float64), jnp.asarray(NOT_BACK, jnp.int32)


def _return_going(c, n_steps):
    i, _, code = c
    return (code == NOT_BACK) & (i < n_steps)


def _return_step(c, orbit, params, tol, config):
    i, q, _ = c
    q_next, info, _ = step(q, params, config)
    back = jnp.min(jnp.max(jnp.abs(orbit - q_next), axis=-1)) <= tol
    code = jnp.where(info.status != Status.OK, info.status, jnp.where(back, RETURNED, NOT_BACK))
    return i + 1, q_next, code.astype(jnp.int32)


def _return_walk(q0, orbit, params, n_steps, tol, config):
    """Walk from ``q0`` until it fails, returns to ``orbit`` (MAX_PERIOD, 3) within ``tol``
    (inf-norm), or has done ``n_steps`` steps: ``(code, steps)`` (module docstring)."""
    steps, _, code = jax.lax.while_loop(
        lambda c: _return_going(c, n_steps),
        lambda c: _return_step(c, orbit, params, tol, config),
        _return_start(q0),
    )
    return code, steps


def _measure(codes, steps, deltas) -> Basin:
    """``L_i = h_i * #returned`` from the codes (..., 3, n) over the grids ``deltas``."""
    spacing = deltas[..., 1] - deltas[..., 0]
    lengths = jnp.sum(codes == RETURNED, axis=-1) * spacing
    return Basin(lengths=lengths, scaled=lengths * SCALE, deltas=deltas, codes=codes, steps=steps)


@saved
@eqx.filter_jit
def _basin_point(q_star, period, params, deltas, n_steps, tol, config):
    q_star = jnp.asarray(q_star, jnp.float64)
    starts = q_star + deltas[..., None] * jnp.eye(3)[:, None, :]  # (3, n, 3)
    orbit = _orbit(q_star, period, params, config)
    walk = jax.vmap(jax.vmap(lambda q: _return_walk(q, orbit, params, n_steps, tol, config)))
    codes, steps = walk(starts)
    return _measure(codes, steps, deltas)


def basin_lengths(
    q_star,
    period,
    params: Params,
    half_width=DEFAULT_HALF_WIDTH,
    n: int = DEFAULT_N,
    n_steps: int = DEFAULT_N_STEPS,
    tol: float = DEFAULT_TOL,
    config: SolverConfig = DEFAULT_CONFIG,
) -> Basin:
    """The basins of the orbit through ``q_star`` (3,) of period ``period`` for one walker
    ``params`` (shape ()), along each coordinate over ``[-half_width_i, half_width_i]`` with
    ``n`` (odd) perturbations; ``n_steps`` steps decide, ``tol`` is the return distance.
    One jitted program, its 3 n walks vmapped (module docstring)."""
    deltas = jnp.asarray(perturbations(half_width, n))
    return _basin_point(q_star, jnp.asarray(period, jnp.int32), params, deltas, n_steps, tol, config)


@saved
@eqx.filter_jit
def _orbits_block(q_stars, periods, params, config):
    return jax.vmap(lambda q, P, p: _orbit(q, P, p, config))(q_stars, periods, params)


@saved
@eqx.filter_jit
def _walks_queue(starts, orbits, params, n, n_steps, tol, config, lanes):
    """``_return_walk`` from the first ``n`` rows, ``lanes`` at a time (``hybrid.blocks.lane_pool``:
    a lane whose walk is decided takes the next): ``(codes, steps)``."""
    return while_pool(
        lambda row: _return_start(row[0]),
        lambda c, row: _return_going(c, n_steps),
        lambda c, row: _return_step(c, row[1], row[2], tol, config),
        lambda c: (c[2], c[0]),
        (starts, orbits, params), n, lanes,
    )  # fmt: skip


def _walk_lanes(starts, point, q_stars, periods, params, n_steps, tol, config, block, progress):
    """Codes and steps of the walks from ``starts`` (lanes, 3), lane ``k`` towards the orbit of
    point ``point[k]`` of ``(q_stars, periods, params)``: orbits first in fixed blocks, then the
    walks in queues of ``QUEUE``, ``block`` at a time."""
    orbits = in_blocks(_orbits_block, block, (q_stars, periods, params), config)
    inputs = (np.asarray(starts), orbits[point], jax.tree_util.tree_map(rows(point), params))
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(point), unit="walk", desc="basins", smoothing=0.1)
    try:
        return in_queues(
            _walks_queue, QUEUE, inputs, n_steps, tol, config, block, progress=None if bar is None else bar.update
        )
    finally:
        if bar is not None:
            bar.close()


def basins_batch(
    q_stars,
    periods,
    params: Params,
    half_width=DEFAULT_HALF_WIDTH,
    n: int = DEFAULT_N,
    n_steps: int = DEFAULT_N_STEPS,
    tol: float = DEFAULT_TOL,
    config: SolverConfig = DEFAULT_CONFIG,
    block: int = DEFAULT_BLOCK,
    progress: bool = False,
) -> Basin:
    """``basin_lengths`` at every orbit ``q_stars`` (m, 3), ``periods`` (m,), of the walkers
    ``params`` (batch shape (m,); any fields may vary). The m x 3 x n walks are one flattened
    batch, point-major, walked ``block`` at a time; ``progress``: a tqdm bar over the walks. Returns a ``Basin`` with leading dim m, as numpy arrays."""
    q_stars = np.asarray(q_stars, np.float64).reshape(-1, 3)
    m = len(q_stars)
    periods = np.broadcast_to(np.asarray(periods, np.int32), (m,))
    if params.shape != (m,):
        raise ValueError(f"params must have batch shape ({m},) (one walker per orbit), got {params.shape}")
    deltas = perturbations(half_width, n)
    starts = q_stars[:, None, None, :] + deltas[None, :, :, None] * np.eye(3)[None, :, None, :]  # (m, 3, n, 3)
    point = np.repeat(np.arange(m), 3 * n)
    codes, steps = _walk_lanes(
        starts.reshape(-1, 3), point, q_stars, periods, params, n_steps, tol, config, block, progress
    )
    basin = _measure(codes.reshape(m, 3, n), steps.reshape(m, 3, n), np.broadcast_to(deltas, (m, 3, n)))
    return jax.tree_util.tree_map(np.asarray, basin)


def basin_slice(
    q_star,
    period,
    params: Params,
    coords=(0, 2),
    n=(41, 41),
    half_width=DEFAULT_HALF_WIDTH,
    n_steps: int = DEFAULT_N_STEPS,
    tol: float = DEFAULT_TOL,
    config: SolverConfig = DEFAULT_CONFIG,
    block: int = DEFAULT_BLOCK,
    progress: bool = False,
):
    """Outcome codes on a 2-D slice through ``q_star`` in the coordinates ``coords = (i, j)``
    (the third held at ``q_star``): starts ``q* + delta_a e_i + delta_b e_j`` over the grids of
    ``perturbations`` with ``n = (n_i, n_j)`` (odd) points and ``half_width`` (3,) (of which
    entries i and j are used). Returns ``(codes (n_i, n_j), (x (n_i,), y (n_j,)))`` with
    ``x, y`` the absolute values of coordinates i and j; ``q*`` sits at the middle of both."""
    i, j = coords
    if i == j or not {i, j} <= {0, 1, 2}:
        raise ValueError(f"coords must be two different coordinates in 0, 1, 2, got {coords}")
    q_star = np.asarray(q_star, np.float64)
    if params.shape != ():
        raise ValueError(f"basin_slice takes one walker, got params of batch shape {params.shape}")
    half_width = np.broadcast_to(np.asarray(half_width, np.float64), (3,))
    da, db = perturbations(half_width[i], n[0])[0], perturbations(half_width[j], n[1])[0]
    starts = np.broadcast_to(q_star, (n[0], n[1], 3)).copy()
    starts[..., i] += da[:, None]
    starts[..., j] += db[None, :]
    batch = jax.tree_util.tree_map(lambda x: np.asarray(x)[None], params)
    codes, _ = _walk_lanes(
        starts.reshape(-1, 3),
        np.zeros(n[0] * n[1], int),
        q_star[None],
        np.asarray([period], np.int32),
        batch,
        n_steps,
        tol,
        config,
        block,
        progress,
    )
    return codes.reshape(n), (q_star[i] + da, q_star[j] + db)


def atlas_basins(
    ds,
    stride=5,
    n: int = DEFAULT_N,
    half_width=DEFAULT_HALF_WIDTH,
    n_steps: int = DEFAULT_N_STEPS,
    tol: float = DEFAULT_TOL,
    config: SolverConfig = DEFAULT_CONFIG,
    block: int = DEFAULT_BLOCK,
    progress: bool = False,
):
    """The atlas ``ds`` (``atlas.to_dataset``) with the scaled basin lengths of its stable
    gaits as three variables ``basin_dtheta_s``, ``basin_theta_n``, ``basin_dtheta_n`` (dims
    of ``status``). Only every ``stride``-th point along each swept axis (an int or one per
    axis; indices 0, stride, 2 stride, ...) is computed; NaN where not computed or where there
    is no stable gait. One ``basins_batch`` over all of them."""
    dims = ds["status"].dims
    strides = np.broadcast_to(np.asarray(stride, int), (len(dims),))
    if np.any(strides < 1):
        raise ValueError(f"stride must be >= 1, got {stride}")
    on_grid = np.ones(ds["status"].shape, bool)
    for axis, s in enumerate(strides):
        shape = [1] * len(dims)
        shape[axis] = -1
        on_grid &= (np.arange(ds["status"].shape[axis]) % s == 0).reshape(shape)
    picked = np.argwhere(stable_mask(ds) & on_grid)
    fields = {f: np.full(len(picked), float(ds.attrs[f])) for f in FIELDS if f in ds.attrs}
    for axis, d in enumerate(dims):
        fields[d] = ds[d].values[picked[:, axis]]
    out = ds.copy()
    values = np.full((3,) + ds["status"].shape, np.nan)
    if len(picked):
        index = tuple(picked.T)
        basin = basins_batch(
            ds["fixed_point"].values[index],
            ds["period"].values[index],
            Params(**dataset_statics(ds), **fields),
            half_width,
            n,
            n_steps,
            tol,
            config,
            block,
            progress,
        )
        values[(slice(None),) + index] = basin.scaled.T
    half_width = np.broadcast_to(np.asarray(half_width, np.float64), (3,))
    for c, (name, coord) in enumerate(zip(VARIABLES, COORDS)):
        out[name] = (dims, values[c])
        out[name].attrs = dict(
            long_name=f"scaled basin length along {coord}",
            units="1",
            description=(
                f"h * (number of perturbations q* + delta e_{c}, delta in [-{half_width[c]:g}, {half_width[c]:g}] "
                f"on {n} points, that return to the gait within tol) * scale"
            ),
            scale=float(SCALE[c]),
            half_width=float(half_width[c]),
            n=n,
            n_steps=n_steps,
            tol=tol,
            stride=strides.tolist(),
        )
    return out
