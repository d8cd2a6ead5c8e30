"""The gait atlas: the attractor at every point of a parameter grid (paper Fig. 3).

Basins are small (docs/model.md, "Finding gaits"), so a grid is solved by continuation in
waves: wave 0 solves the seed points; each later wave solves every not-yet-solved neighbour
(8-way) of the points the previous wave solved, by following that neighbour's orbit to the
point in as many parameter sub-steps as it needs (``attractors.continued_attractors``): where
the orbit arrives stable it is the attractor; where it lost stability on the way (a
period-doubling band) or could not be followed, walks from the tracked state find the new
attractor. A point that failed from one neighbour is tried once more from another. When the
waves stop, the points no wave reached walk from the orbit of the nearest solved point (a
bridging wave, across bands without gaits: a walker started in the nearest gait; its orbit is
not followed there, since the band between has no orbit to follow); when those stop too,
``find_gait`` (what ``tcaacg walk`` does) searches every point still without a gait
(``search=True``), and the waves go on from what it found. Only solved points are ever
continued from: a failure's state is never used.

A wave runs in two steps, each cut into chunks of at most ``chunk_size`` points, and into at
least ``workers`` chunks when it has enough points (continuation waves are often smaller than a
chunk): first every orbit is tracked (``attractors.tracked_attractors``), chunked per period
of the orbit, longest first (tracking a period-P orbit costs P maps per Newton iteration, so
the long periods held up whole waves while the other workers idled), then the points where it
did not arrive stable walk (``attractors_batch``), chunked afresh, so that the walks of the
whole wave share vmapped blocks and workers (a bridging wave has the second step only). Each
chunk is one task submitted to
a ``concurrent.futures.Executor`` (in-process by default). With
``store=DIR`` each finished chunk is written to ``DIR`` as it completes (atomically, with a
checksum: ``store.py``), and a rerun with the same grid and store loads finished chunks instead
of recomputing them (the waves are deterministic, so an interrupted sweep resumes where it
stopped).
"""

import os
import sys
from concurrent.futures import Executor, Future
from pathlib import Path

import numpy as np

from ..hybrid.files import remove_stale_temporaries
from ..hybrid.programs import release_if_crowded
from ..model.params import PARAMETER_FIELDS as FIELDS
from ..model.params import Params
from ..model.status import PUSHOFF_CLASS_NAMES, STATUS_NAMES, Status
from .store import load_chunk, save_chunk, store_key

# The fewest points worth a worker's chunk of their own: a round of the tracking queue's 8 lanes,
# or a block of walks (``batches.WALK_LANES``, two per point). A wave's steps of 9-16 points ran
# in one chunk, one worker idle while it walked (18 s of the paper grid's 150 s on 2 workers).
MIN_SHARE = 8
OUTPUTS = (
    "status",
    "period",
    "q",
    "max_abs_eig",
    "residual",
    "speed",
    "mcot",
    "step_length",
    "step_time",
    "impact_loss",
    "energy_in",
    "pushoff_class",
)


class InProcessExecutor(Executor):
    """Runs each task at once in this process (the default executor)."""

    def submit(self, fn, /, *args, **kwargs):
        future = Future()
        future.set_result(fn(*args, **kwargs))
        return future


EXTRA_OUTPUTS = {"track": ("start",), "settle": (), "search": ("found",)}  # per task kind, beside OUTPUTS


def solve_chunk(
    kind: str,
    qs: np.ndarray,
    periods: np.ndarray,
    sources: dict,
    fields: dict,
    mode: str,
    n_iter: int,
    pushoff_timing: str = "pre",
) -> dict:
    """One chunk of an atlas (top-level, so that worker processes can run it).

    The two steps of ``attractors.continued_attractors``, as separate tasks: ``kind == "track"``:
    the orbits of the solved walkers ``sources`` (period ``periods``, through ``qs``) followed
    to the walkers ``fields`` (``tracked_attractors``; ``start`` is where step 2 begins);
    ``kind == "settle"``: ``attractors_batch`` from the states ``qs`` at the walkers ``fields``
    (``periods``, ``sources`` unused). ``kind == "search"``: ``find_gait`` at each walker
    (``qs``, ``periods``, ``sources`` unused), its gait then measured as a continued one from
    itself; ``found`` marks the walkers where it found one. ``mode`` and ``pushoff_timing``: the
    walkers' static ``Params`` fields."""
    import jax
    import jax.numpy as jnp

    from .attractors import attractors_batch, continued_attractors, tracked_attractors

    # A worker process of the command line shares its persistent compilation cache.
    if os.environ.get("TCAACG_CACHE") and jax.config.jax_compilation_cache_dir != os.environ["TCAACG_CACHE"]:
        jax.config.update("jax_compilation_cache_dir", os.environ["TCAACG_CACHE"])
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    release_if_crowded()  # a process running many atlases must not run out of memory mappings
    target = Params(mode=mode, pushoff_timing=pushoff_timing, **fields)
    if kind == "track":
        found, start = tracked_attractors(
            qs, periods, Params(mode=mode, pushoff_timing=pushoff_timing, **sources), target
        )
        return {**{name: np.asarray(getattr(found, name)) for name in OUTPUTS}, "start": start}
    if kind == "settle":
        got = attractors_batch(jnp.asarray(qs), target, n_iter)
        return {name: np.asarray(getattr(got, name)) for name in OUTPUTS}
    from .search import find_gait

    found = np.zeros(len(periods), bool)
    qs, periods = np.zeros((len(periods), 3)), np.ones(len(periods), np.int64)
    for i in range(len(periods)):
        gait = find_gait(target[i])
        if gait.status == "ok":
            found[i], qs[i], periods[i] = True, gait.fixed_point, gait.period
    out = {name: np.zeros((len(periods),) + ((3,) if name == "q" else ())) for name in OUTPUTS}
    out["status"] = np.full(len(periods), Status.APERIODIC, np.int64)
    if found.any():
        pick = np.flatnonzero(found)
        got = continued_attractors(jnp.asarray(qs[pick]), periods[pick], target[pick], target[pick], n_iter)
        for name in OUTPUTS:
            out[name][pick] = np.asarray(getattr(got, name))
    out["found"] = found
    return out


def _rows_of(walker: Params, n: int) -> dict:
    """The fields of the scalar ``walker`` as ``n`` equal rows, as ``solve_chunk`` takes them."""
    return {f: np.full(n, float(getattr(walker, f))) for f in FIELDS}


WARM_UP_KINDS = ("track", "settle")  # the kinds whose programs a worker loads before the first wave


def warm_up(kind: str, walker: Params) -> None:
    """Load or compile the programs of ``kind`` chunks in this process, by solving one chunk of
    one point of that kind at the scalar ``walker`` from ``search.default_start`` (two steps of
    walk: the step counts are traced, so the programs are those of any chunk); its result is
    unused. ``sweep`` runs it in each worker while it searches the seed, so that the workers'
    start (spawning, imports, programs) overlaps the search and each program is compiled by one
    worker, not by each in turn on the first wave's critical path."""
    from .search import default_start

    fields = _rows_of(walker, 1)
    q = default_start(walker)[None]
    solve_chunk(kind, q, np.ones(1, np.int64), fields, fields, walker.mode, 2, walker.pushoff_timing)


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
    search: bool = True,
):
    """Attractors over the 1-D or 2-D grid ``axes`` (``{field: values[, field2: values2]}``)
    of the walker ``base`` (a scalar ``Params``); ``seeds`` maps grid indices (``(i,)`` or
    ``(i, j)``) to a start state (period 1) or a ``(state, period)`` pair of a gait there.
    Returns a dict of numpy arrays of the grid's shape (``q`` has a trailing 3) plus
    ``attempts`` and ``searched``. ``workers``: how many chunks the executor runs at once.
    ``progress``: ``True`` for a tqdm progress bar, a callable ``progress(done, total)`` called
    after every chunk, or False/None for none: ``done`` counts the points with a result and the
    points searched, ``total`` the grid's points plus those the search has been given (it grows
    when the search starts). ``search``:
    run ``find_gait`` at every point that continuation leaves without a gait (module
    docstring); every gait ``tcaacg walk`` finds at a grid point is then in the atlas."""
    names = list(axes)
    if len(names) not in (1, 2):
        raise ValueError(f"atlas sweeps one or two parameters, got {names}")
    values = [np.asarray(axes[n], np.float64) for n in names]
    shape = tuple(len(v) for v in values)
    executor = executor or InProcessExecutor()
    store = None if store is None else Path(store)
    seeds = {tuple(ij): (s if isinstance(s, tuple) else (s, 1)) for ij, s in seeds.items()}
    key = _grid_key(base, axes, seeds, n_iter, chunk_size, workers)
    if store is not None:
        store.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(store)

    result = {name: np.zeros(shape + ((3,) if name == "q" else ()), np.float64) for name in OUTPUTS}
    result["status"] = np.full(shape, -1, np.int64)  # -1: not computed yet
    result["period"] = np.zeros(shape, np.int64)
    result["pushoff_class"] = np.zeros(shape, np.int64)
    attempts = np.zeros(shape, np.int64)
    searched = np.zeros(shape, bool)
    total = int(np.prod(shape))
    bar = None
    if progress is True:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, unit="point", desc="atlas", smoothing=0.1)

        def progress(done, work):
            bar.total = work
            bar.update(done - bar.n)

    elif not callable(progress):
        progress = None  # False or None: no progress report

    def point_fields(points):
        fields = _rows_of(base, len(points))
        for n, v in zip(names, values):
            fields[n] = v[[ij[names.index(n)] for ij in points]]
        return fields

    to_search = 0  # points given to the search so far (progress)

    def run_chunks(wave, kind, groups, inputs, merge, size=chunk_size):
        """Solve the grid points of ``groups`` (lists of points) in chunks of ``kind`` tasks
        (``solve_chunk``), each loaded from the store when it holds it; ``inputs(points) ->
        (qs, periods, sources)``; ``merge(points, out)`` takes each chunk's outputs, in order."""
        chunks = []
        for points in groups:
            # Each group in at least one chunk per worker: continuation waves are often smaller
            # than a chunk, and the workers should share the costly groups.
            n_chunks = max(-(-len(points) // size), min(workers, -(-len(points) // MIN_SHARE)))
            chunks += [[points[i] for i in c] for c in np.array_split(np.arange(len(points)), n_chunks)]
        # A chunk file holds its grid points too, so that it is read only as those points' results.
        keys = OUTPUTS + EXTRA_OUTPUTS[kind] + ("points",)
        futures = []
        for c, chunk in enumerate(chunks):
            path = None if store is None else store / f"{key}-wave{wave:04d}-{kind}{c:04d}.npz"
            out = None if path is None else load_chunk(path, keys, len(chunk), {"points": np.array(chunk)})
            if out is not None:
                futures.append((chunk, path, out, None))
                continue
            qs, periods, sources = inputs(chunk)
            task = (
                kind,
                qs,
                periods,
                point_fields(sources),
                point_fields(chunk),
                base.mode,
                n_iter,
                base.pushoff_timing,
            )
            futures.append((chunk, path, None, executor.submit(solve_chunk, *task)))
        for chunk, path, out, future in futures:
            if future is not None:
                out = future.result()
                if path is not None:
                    save_chunk(path, {**out, "points": np.array(chunk)})
            merge(chunk, out)
            if progress is not None:
                progress(int(np.sum(result["status"] >= 0) + np.sum(searched)), total + to_search)

    def keep(ij, out, k):
        if result["status"][ij] != Status.OK:
            for name in OUTPUTS:
                result[name][ij] = out[name][k]

    def run_wave(wave, starts, kind):
        """``starts``: {target index: source index, or None for a seed} (kinds "continue" and
        "bridge": the latter walks from the source's orbit without tracking it), or {target
        index: None} (kind "search")."""
        nonlocal to_search
        if kind == "search":

            def merge_search(chunk, out):
                for k, ij in enumerate(chunk):
                    searched[ij] = True
                    if out["found"][k] or result["status"][ij] < 0:  # else keep the code continuation gave
                        keep(ij, out, k)

            blank = lambda chunk: (np.zeros((len(chunk), 3)), np.ones(len(chunk), np.int64), chunk)  # noqa: E731
            # find_gait runs point by point, so small chunks cost nothing in speed and report
            # progress (and reach the store) every few points.
            to_search += len(starts)
            run_chunks(wave, "search", [sorted(starts)], blank, merge_search, size=min(chunk_size, MIN_SHARE))
            return

        def source(ij):  # (state, period) of the orbit continued to ij
            return seeds[ij] if starts[ij] is None else (result["q"][starts[ij]], result["period"][starts[ij]])

        # Step 1, tracking, chunked per period of the orbit followed (its cost grows with the
        # period, and the blocks of a period are vmapped together), the longest periods first so
        # that they start first; step 2, the walks, for every point of the wave where the orbit
        # did not arrive stable, chunked afresh so that the wave's walks share blocks and workers.
        order = sorted(starts, key=lambda ij: (-int(source(ij)[1]), ij))
        periods = [int(source(ij)[1]) for ij in order]
        by_period = [[ij for ij, p in zip(order, periods) if p == period] for period in dict.fromkeys(periods)]
        untracked = {}  # {point: start state} where the orbit did not arrive stable

        def track_inputs(chunk):
            qs, periods = zip(*(source(ij) for ij in chunk))
            return np.stack(qs), np.array(periods, np.int64), [ij if starts[ij] is None else starts[ij] for ij in chunk]

        def merge_track(chunk, out):
            for k, ij in enumerate(chunk):
                attempts[ij] += 1
                if out["status"][k] == Status.OK:
                    keep(ij, out, k)
                else:
                    untracked[ij] = out["start"][k]  # where step 2 begins

        def merge_settle(chunk, out):
            for k, ij in enumerate(chunk):
                keep(ij, out, k)

        if kind == "bridge":
            for ij in order:
                attempts[ij] += 1
                untracked[ij] = np.array(source(ij)[0])
        else:
            run_chunks(wave, "track", by_period, track_inputs, merge_track)
        if untracked:
            rest = [ij for ij in order if ij in untracked]
            run_chunks(
                wave,
                "settle",
                [rest],
                lambda chunk: (np.stack([untracked[ij] for ij in chunk]), None, chunk),
                merge_settle,
            )

    def next_wave(solved_now):
        starts = {}
        for ij in solved_now:
            for nb in _neighbours(ij, shape):
                if result["status"][nb] != Status.OK and attempts[nb] < 2 and nb not in starts:
                    starts[nb] = ij
        return starts

    wave, kind, starts = 0, "continue", {ij: None for ij in seeds}
    while starts:
        run_wave(wave, starts, kind)
        wave += 1
        starts = next_wave([ij for ij in starts if result["status"][ij] == Status.OK])
        kind = "continue"
        if starts:
            continue
        solved = np.argwhere(result["status"] == Status.OK)
        untried = [tuple(ij) for ij in np.argwhere(attempts == 0)]
        if untried and len(solved):
            # A bridging wave: every point no wave reached walks from the nearest solved point's
            # orbit; the waves then go on from what it solved (regions cut off by a band without
            # gaits). Tracking those orbits across the band failed at every one of the paper
            # grid's 4,428 such points and took 42 % of its atlas (README, "Atlas throughput").
            for ij in untried:
                starts[ij] = tuple(solved[np.argmin(np.sum((solved - np.asarray(ij)) ** 2, axis=1))])
            kind = "bridge"
        elif untried:
            # No gait anywhere yet, so nothing to continue from: every point no wave reached
            # walks from the state of the nearest seed, and so gets a code of its own.
            for ij in untried:
                seeds[ij] = seeds[min(seeds, key=lambda s: sum((a - b) ** 2 for a, b in zip(s, ij)))]
                starts[ij] = None
        elif search:
            # The last resort, what ``tcaacg walk`` does, at every point still without a gait.
            starts = {tuple(ij): None for ij in np.argwhere((result["status"] != Status.OK) & ~searched)}
            kind = "search"
    if bar is not None:
        bar.close()
    result["attempts"] = attempts
    result["searched"] = searched
    return result


def _grid_key(base, axes, seeds, n_iter, chunk_size, workers) -> str:
    """A short hash naming this sweep's chunk files, so a store can hold several sweeps. Not of
    ``search``: the waves before the first search are the same either way, so a sweep stored
    with ``search=False`` resumes with ``search=True`` into its search (its chunks: ``search``)."""
    spec = {
        "base": {f: float(getattr(base, f)) for f in FIELDS},
        "mode": base.mode,
        # Only where it is not the default, so the chunk files of earlier sweeps keep their names.
        **({"pushoff_timing": base.pushoff_timing} if base.pushoff_timing != "pre" else {}),
        "axes": {k: np.asarray(v, np.float64).round(15).tolist() for k, v in axes.items()},
        "seeds": {str(k): [np.asarray(q, np.float64).round(15).tolist(), int(p)] for k, (q, p) in seeds.items()},
        "n_iter": n_iter,
        "chunk_size": chunk_size,
        "workers": workers,
    }
    return store_key(spec)


def to_dataset(result: dict, base, axes: dict):
    """The atlas as a labelled ``xarray.Dataset``: one coordinate per swept parameter, a
    ``component`` dimension for the fixed point [theta_s', theta_n, theta_n'], and the walker's
    other parameters and the package version in its attributes."""
    from importlib.metadata import version

    import xarray as xr

    dims = tuple(axes)
    coords = {name: np.asarray(v, np.float64) for name, v in axes.items()}
    coords["component"] = ["theta_s_dot", "theta_n", "theta_n_dot"]
    # ``attempts`` and ``searched`` describe the sweep; a result put together otherwise may lack them.
    data = {name: (dims, result[name]) for name in OUTPUTS + ("attempts", "searched") if name != "q" and name in result}
    data["fixed_point"] = (dims + ("component",), result["q"])
    attrs = {f: float(getattr(base, f)) for f in FIELDS if f not in axes}
    attrs.update(
        mode=base.mode,
        pushoff_timing=base.pushoff_timing,
        tcaacg_jax_version=version("tcaacg_jax"),
        status_names=",".join(STATUS_NAMES),
        pushoff_class_names=",".join(PUSHOFF_CLASS_NAMES),
    )
    return xr.Dataset(data, coords=coords, attrs=attrs)


def sweep(
    axes: dict,
    scalars: dict | None = None,
    mode: str = "spring",
    workers: int = 1,
    store=None,
    n_iter: int = 120,
    chunk_size: int = 128,
    progress=True,
    log=None,
    executor: Executor | None = None,
    search: bool = True,
    pushoff_timing: str = "pre",
):
    """The atlas of a walker over ``axes`` (``{field: values}``, one or two fields), seeded and
    run as ``tcaacg atlas`` does; returns the ``xarray.Dataset`` of ``to_dataset``.

    ``scalars``: the walker's other fields (defaults otherwise). The seed is the gait
    ``find_gait`` finds at the grid point nearest the centre, trying the three points nearest
    it, then points a quarter, a half and three quarters of the way out (basins are small, so
    the coarse search misses some walking points). ``workers > 1`` runs chunks in that many
    processes: those of ``executor`` if given (so several sweeps share its compiled programs),
    else of a pool spawned for this sweep. ``log``: a callable for one-line messages.
    ``search``: ``find_gait`` at every point continuation leaves without a gait (``atlas``).
    ``mode``, ``pushoff_timing``: the walker's static ``Params`` fields."""
    from .search import find_gait

    scalars = dict(scalars or {})
    names = list(axes)
    axes = {n: np.atleast_1d(np.asarray(axes[n], np.float64)) for n in names}
    if len(names) not in (1, 2):
        raise ValueError(f"an atlas sweeps one or two parameters, got {names}")
    # Check every grid value once, as a batch, before any work.
    grid = np.meshgrid(*axes.values(), indexing="ij")
    Params(mode=mode, pushoff_timing=pushoff_timing, **scalars, **{n: g.ravel() for n, g in zip(names, grid)})
    shape = tuple(len(axes[n]) for n in names)
    cells = sorted(np.ndindex(shape), key=lambda ij: sum((i - (n - 1) / 2) ** 2 for i, n in zip(ij, shape)))
    quarter = max(1, len(cells) // 4)

    def walker(cell):
        return Params(
            mode=mode, pushoff_timing=pushoff_timing, **scalars, **{n: float(axes[n][i]) for n, i in zip(names, cell)}
        )

    own = executor is None and workers > 1
    if own:
        executor = process_pool(workers)
    if workers > 1:
        # The workers start (and load or compile their programs) while this process searches.
        for w in range(workers):
            executor.submit(warm_up, WARM_UP_KINDS[w % len(WARM_UP_KINDS)], walker(cells[0]))
    try:
        # The three cells nearest the centre, then every quarter of the grid, each once.
        for seed in dict.fromkeys(cells[:3] + cells[quarter::quarter]):
            base = walker(seed)
            if log is not None:
                log("seed: searching a gait at " + ", ".join(f"{n}={axes[n][i]:g}" for n, i in zip(names, seed)))
            gait = find_gait(base)
            if gait.status == "ok":
                break
        else:
            raise ValueError(
                "no gait found near the grid centre to continue from; choose ranges around a walking point"
            )
        result = atlas(
            base,
            axes,
            {seed: (np.asarray(gait.fixed_point), gait.period)},
            n_iter=n_iter,
            chunk_size=chunk_size,
            workers=workers,
            executor=executor,
            store=store,
            progress=progress,
            search=search,
        )
    finally:
        if own:
            executor.shutdown()
    return to_dataset(result, base, axes)


def point_params(ds, index: tuple) -> Params:
    """The walker at grid ``index`` of an atlas dataset (swept coordinates + attributes)."""
    dims = ds["status"].dims
    values = {f: float(ds.attrs[f]) for f in FIELDS if f in ds.attrs}
    values.update({d: float(ds[d].values[i]) for d, i in zip(dims, index)})
    return Params(**dataset_statics(ds), **values)


def dataset_statics(ds) -> dict:
    """The static ``Params`` fields of an atlas dataset's walker (``mode``, ``pushoff_timing``; the
    defaults where a dataset written before them lacks them)."""
    return {"mode": ds.attrs.get("mode", "spring"), "pushoff_timing": ds.attrs.get("pushoff_timing", "pre")}


def stable_mask(ds) -> np.ndarray:
    """Grid points with a stable gait of any period (status OK, lambda_max < 1)."""
    return (ds["status"].values == Status.OK) & (ds["max_abs_eig"].values < 1)


def breakdown(ds) -> dict:
    """What an atlas dataset holds: ``points``, ``walk`` (status OK), ``stable`` and
    ``stable_by_period`` (``{period: count}``), and ``failures`` (``{status name: count}``, the
    points without a gait by their failure code)."""
    status, stable = ds["status"].values, stable_mask(ds)
    periods = ds["period"].values[stable]
    return {
        "points": int(status.size),
        "walk": int(np.sum(status == Status.OK)),
        "stable": int(np.sum(stable)),
        "stable_by_period": {int(p): int(np.sum(periods == p)) for p in np.unique(periods)},
        "failures": {STATUS_NAMES[c]: int(np.sum(status == c)) for c in np.unique(status) if c != Status.OK},
    }


def breakdown_line(b: dict) -> str:
    """A ``breakdown`` in one line, as ``tcaacg atlas`` prints it (also from its JSON form, as
    ``numbers.json`` holds it: periods as strings)."""
    periods = ", ".join(f"{n} period {p}" for p, n in b["stable_by_period"].items()) or "none"
    failures = ", ".join(f"{name} {n}" for name, n in b["failures"].items()) or "none"
    return f"{b['walk']} of {b['points']} points walk, {b['stable']} stable ({periods}); no gait: {failures}"


def process_pool(workers: int) -> Executor:
    """A pool of ``workers`` spawned processes for ``atlas`` chunks (spawned: JAX is not
    fork-safe) that survives the death of a worker (``RespawningPool``)."""
    return RespawningPool(workers)


class RespawningPool(Executor):
    """``workers`` spawned worker processes; a task whose worker died (killed, out of memory: the
    pool is then broken for every task it holds) runs again in a new pool, up to ``retries`` times,
    so an atlas completes. Only ``submit(...).result()`` is offered, which is what ``atlas`` uses."""

    def __init__(self, workers: int, retries: int = 2):
        import threading

        self.workers, self.retries = workers, retries
        self._lock = threading.Lock()
        self._pool = self._new_pool()

    def _new_pool(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        return ProcessPoolExecutor(max_workers=self.workers, mp_context=multiprocessing.get_context("spawn"))

    def _run(self, task):
        with self._lock:
            pool = self._pool
        fn, args, kwargs = task
        return pool, pool.submit(fn, *args, **kwargs)

    def _respawn(self, broken):
        with self._lock:
            if self._pool is broken:  # the first task to find it broken replaces it
                broken.shutdown(wait=False, cancel_futures=True)
                self._pool = self._new_pool()

    def submit(self, fn, /, *args, **kwargs):
        return _Retried(self, (fn, args, kwargs))

    def shutdown(self, wait=True, *, cancel_futures=False):
        self._pool.shutdown(wait=wait, cancel_futures=cancel_futures)


class _Retried:
    """A task of a ``RespawningPool``: ``result()`` runs it again in a new pool when its worker died."""

    def __init__(self, owner: RespawningPool, task):
        self._owner, self._task = owner, task
        self._pool, self._future = owner._run(task)

    def result(self, timeout=None):
        from concurrent.futures.process import BrokenProcessPool

        for attempt in range(self._owner.retries + 1):
            try:
                return self._future.result(timeout)
            except BrokenProcessPool:
                if attempt == self._owner.retries:
                    raise
                print("tcaacg: a worker process died; its chunk runs again in a new pool", file=sys.stderr)
                self._owner._respawn(self._pool)
                self._pool, self._future = self._owner._run(self._task)
