"""The gait atlas: the attractor at every point of a parameter grid (paper Fig. 3).

Basins are small (MODEL.md, "Finding gaits"), so a grid is solved by continuation in waves:
wave 0 solves the seed points; each later wave solves every not-yet-solved neighbour (8-way)
of the points the previous wave solved, starting from that neighbour's fixed point. A point
that failed from one neighbour is tried once more from another. When the waves stop, the
points no wave reached are tried from the nearest solved point (a bridging wave, across bands
without gaits), and the waves go on from what that solved. Every point thus carries the status
of a real computation.

A wave is cut into chunks of at most ``chunk_size`` points, and into at least ``workers``
chunks when it has enough points (continuation waves are often smaller than a chunk); each chunk is one vmapped
``attractors_batch`` call, submitted to a ``concurrent.futures.Executor`` (in-process by
default). With ``store=DIR`` each finished chunk is written to ``DIR`` as it completes, and a
rerun with the same grid and store loads finished chunks instead of recomputing them (the waves
are deterministic, so an interrupted sweep resumes where it stopped).
"""

import hashlib
import json
from concurrent.futures import Executor, Future
from pathlib import Path

import numpy as np

from .status import Status

FIELDS = ("m_b", "l", "g", "b", "k", "r0", "trig", "slope", "energy")
MIN_SHARE = 16  # fewest points worth a worker's chunk of their own
OUTPUTS = (
    "status", "period", "q", "max_abs_eig", "residual", "speed", "mcot", "step_length", "step_time", "impact_loss",
    "energy_in", "pushoff_class",
)


class InProcessExecutor(Executor):
    """Runs each task at once in this process (the default executor)."""

    def submit(self, fn, /, *args, **kwargs):
        future = Future()
        future.set_result(fn(*args, **kwargs))
        return future


def solve_chunk(qs: np.ndarray, fields: dict, mode: str, n_iter: int) -> dict:
    """Attractor search for one chunk (top-level, so that worker processes can run it)."""
    import jax.numpy as jnp

    from .attractor import attractors_batch
    from .params import Params

    out = attractors_batch(jnp.asarray(qs), Params(mode=mode, **fields), n_iter)
    return {name: np.asarray(getattr(out, name)) for name in OUTPUTS}


def _neighbours(index, shape):
    """The grid points next to ``index`` (diagonals included), in 1-D or 2-D."""
    for step in np.ndindex(*(3,) * len(shape)):
        nb = tuple(i + d - 1 for i, d in zip(index, step))
        if nb != tuple(index) and all(0 <= a < n for a, n in zip(nb, shape)):
            yield nb


def atlas(
    base,
    axes: dict,
    seeds: dict,
    n_iter: int = 120,
    chunk_size: int = 128,
    executor: Executor | None = None,
    workers: int = 1,
    store=None,
    progress=None,
):
    """Attractors over the 1-D or 2-D grid ``axes`` (``{field: values[, field2: values2]}``)
    of the walker ``base`` (a scalar ``Params``); ``seeds`` maps grid indices (``(i,)`` or
    ``(i, j)``) to start states. Returns a dict of numpy arrays of the grid's shape (``q`` has a trailing 3) plus
    ``attempts``. ``workers``: how many chunks the executor runs at once. ``progress``:
    ``True`` for a tqdm progress bar (points with a result), a callable ``progress(done,
    total)`` called after every chunk, or False/None for none."""
    names = list(axes)
    if len(names) not in (1, 2):
        raise ValueError(f"atlas sweeps one or two parameters, got {names}")
    values = [np.asarray(axes[n], np.float64) for n in names]
    shape = tuple(len(v) for v in values)
    executor = executor or InProcessExecutor()
    store = None if store is None else Path(store)
    key = _grid_key(base, axes, seeds, n_iter, chunk_size, workers)
    if store is not None:
        store.mkdir(parents=True, exist_ok=True)

    result = {name: np.zeros(shape + ((3,) if name == "q" else ()), np.float64) for name in OUTPUTS}
    result["status"] = np.full(shape, -1, np.int64)  # -1: not computed yet
    result["period"] = np.zeros(shape, np.int64)
    result["pushoff_class"] = np.zeros(shape, np.int64)
    attempts = np.zeros(shape, np.int64)
    total = int(np.prod(shape))
    bar = None
    if progress is True:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, unit="point", desc="atlas", smoothing=0.1)
        progress = lambda done, _: bar.update(done - bar.n)  # noqa: E731
    elif not callable(progress):
        progress = None  # False or None: no progress report

    def run_wave(wave, starts):
        order = sorted(starts)
        # At least one chunk per worker: continuation waves are often smaller than a chunk.
        n_chunks = max(-(-len(order) // chunk_size), min(workers, -(-len(order) // MIN_SHARE)))
        chunks = [[order[i] for i in c] for c in np.array_split(np.arange(len(order)), n_chunks)]
        futures = []
        for c, chunk in enumerate(chunks):
            path = None if store is None else store / f"{key}-wave{wave:04d}-chunk{c:04d}.npz"
            if path is not None and path.exists():
                futures.append((chunk, path, None))
                continue
            fields = {f: np.full(len(chunk), float(getattr(base, f))) for f in FIELDS}
            for n, v in zip(names, values):
                fields[n] = v[[ij[names.index(n)] for ij in chunk]]
            qs = np.stack([starts[ij] for ij in chunk])
            futures.append((chunk, path, executor.submit(solve_chunk, qs, fields, base.mode, n_iter)))
        for chunk, path, future in futures:
            if future is None:
                out = dict(np.load(path))
            else:
                out = future.result()
                if path is not None:
                    np.savez(path.with_suffix(".tmp.npz"), **out)
                    path.with_suffix(".tmp.npz").replace(path)
            for k, ij in enumerate(chunk):
                attempts[ij] += 1
                if result["status"][ij] != Status.OK:
                    for name in OUTPUTS:
                        result[name][ij] = out[name][k]
            if progress is not None:
                progress(int(np.sum(result["status"] >= 0)), total)

    wave, starts = 0, {tuple(ij): np.asarray(q, np.float64) for ij, q in seeds.items()}
    while starts:
        run_wave(wave, starts)
        wave += 1
        solved_now = [ij for ij in starts if result["status"][ij] == Status.OK]
        starts = {}
        for ij in solved_now:
            for nb in _neighbours(ij, shape):
                if result["status"][nb] != Status.OK and attempts[nb] < 2 and nb not in starts:
                    starts[nb] = result["q"][ij]
        solved = np.argwhere(result["status"] == Status.OK)
        untried = [tuple(ij) for ij in np.argwhere(attempts == 0)]
        if not starts and untried and len(solved):
            # A bridging wave: every point no wave reached, from the nearest solved point; the
            # waves then go on from what it solved (regions cut off by a band without gaits).
            for ij in untried:
                nearest = solved[np.argmin(np.sum((solved - np.asarray(ij)) ** 2, axis=1))]
                starts[ij] = result["q"][tuple(nearest)]
    if bar is not None:
        bar.close()
    result["attempts"] = attempts
    return result


def _grid_key(base, axes, seeds, n_iter, chunk_size, workers) -> str:
    """A short hash naming this sweep's chunk files, so a store can hold several sweeps."""
    spec = {
        "base": {f: float(getattr(base, f)) for f in FIELDS},
        "mode": base.mode,
        "axes": {k: np.asarray(v, np.float64).round(15).tolist() for k, v in axes.items()},
        "seeds": {str(tuple(k)): np.asarray(v, np.float64).round(15).tolist() for k, v in seeds.items()},
        "n_iter": n_iter,
        "chunk_size": chunk_size,
        "workers": workers,
    }
    return hashlib.sha1(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:12]


def to_dataset(result: dict, base, axes: dict):
    """The atlas as a labelled ``xarray.Dataset``: one coordinate per swept parameter, a
    ``component`` dimension for the fixed point [theta_s', theta_n, theta_n'], and the walker's
    other parameters and the package version in its attributes."""
    import xarray as xr

    from . import __version__
    from .status import PUSHOFF_CLASS_NAMES, STATUS_NAMES

    dims = tuple(axes)
    coords = {name: np.asarray(v, np.float64) for name, v in axes.items()}
    coords["component"] = ["theta_s_dot", "theta_n", "theta_n_dot"]
    data = {
        name: (dims, result[name])
        for name in OUTPUTS + ("attempts",)
        if name != "q"
    }
    data["fixed_point"] = (dims + ("component",), result["q"])
    attrs = {f: float(getattr(base, f)) for f in FIELDS if f not in axes}
    attrs.update(
        mode=base.mode,
        tcaacg_jax_version=__version__,
        status_names=",".join(STATUS_NAMES),
        pushoff_class_names=",".join(PUSHOFF_CLASS_NAMES),
    )
    return xr.Dataset(data, coords=coords, attrs=attrs)


def sweep(axes: dict, scalars: dict | None = None, mode: str = "spring", workers: int = 1, store=None,
          n_iter: int = 120, chunk_size: int = 128, progress=True, log=None, executor: Executor | None = None):
    """The atlas of a walker over ``axes`` (``{field: values}``, one or two fields), seeded and
    run as ``tcaacg atlas`` does; returns the ``xarray.Dataset`` of ``to_dataset``.

    ``scalars``: the walker's other fields (defaults otherwise). The seed is the gait
    ``find_gait`` finds at the grid point nearest the centre, trying the three points nearest
    it, then points a quarter, a half and three quarters of the way out (basins are small, so
    the coarse search misses some walking points). ``workers > 1`` runs chunks in that many
    processes: those of ``executor`` if given (so several sweeps share its compiled programs),
    else of a pool spawned for this sweep. ``log``: a callable for one-line messages."""
    from .gait import find_gait
    from .params import Params

    scalars = dict(scalars or {})
    names = list(axes)
    axes = {n: np.atleast_1d(np.asarray(axes[n], np.float64)) for n in names}
    if len(names) not in (1, 2):
        raise ValueError(f"an atlas sweeps one or two parameters, got {names}")
    # Check every grid value once, as a batch, before any work.
    grid = np.meshgrid(*axes.values(), indexing="ij")
    Params(mode=mode, **scalars, **{n: g.ravel() for n, g in zip(names, grid)})
    shape = tuple(len(axes[n]) for n in names)
    cells = sorted(np.ndindex(shape), key=lambda ij: sum((i - (n - 1) / 2) ** 2 for i, n in zip(ij, shape)))
    quarter = max(1, len(cells) // 4)
    for seed in cells[:3] + cells[quarter::quarter]:
        base = Params(mode=mode, **scalars, **{n: float(axes[n][i]) for n, i in zip(names, seed)})
        if log is not None:
            log("seed: searching a gait at " + ", ".join(f"{n}={axes[n][i]:g}" for n, i in zip(names, seed)))
        gait = find_gait(base)
        if gait.status == "ok":
            break
    else:
        raise ValueError("no gait found near the grid centre to continue from; choose ranges around a walking point")

    own = executor is None and workers > 1
    if own:
        executor = process_pool(workers)
    try:
        result = atlas(base, axes, {seed: gait.fixed_point}, n_iter=n_iter, chunk_size=chunk_size, workers=workers,
                       executor=executor, store=store, progress=progress)
    finally:
        if own:
            executor.shutdown()
    return to_dataset(result, base, axes)


def process_pool(workers: int) -> Executor:
    """A pool of ``workers`` spawned processes for ``atlas`` chunks (spawned: JAX is not
    fork-safe)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
