"""The gait atlas: the attractor at every point of a parameter grid (paper Fig. 3).

Basins are small (docs/model.md, "Finding gaits"), so a grid is solved by continuation in
waves: wave 0 solves the seed points; each later wave solves every not-yet-solved neighbour
(8-way) of the points the previous wave solved, by following that neighbour's orbit to the
point in as many parameter sub-steps as it needs (``attractors.continued_attractors``): where
the orbit arrives stable it is the attractor; where it lost stability on the way (a
period-doubling band) or could not be followed, walks from the tracked state find the new
attractor. Orbits of period 8 (``UNTRACKED_PERIOD``) are walked from without being followed.
A point that failed from one neighbour is tried once more from another. When the waves stop,
the points no wave reached walk from the orbit of the nearest solved point (a bridging wave,
across bands without gaits: a walker started in the nearest gait; its orbit is not followed
there, since the band between has no orbit to follow); when those stop too,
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
stopped); the result grids are then memory-mapped files in ``DIR`` (``_grids``), and a wave
submits at most ``IN_FLIGHT`` chunks ahead of the one it merges, so that the host's own memory
does not grow with the grid (10^6 points: ``benchmarks/bench_atlas_host.py``).

The host keeps a wave as arrays of flat grid indices (row-major, so sorted indices are sorted
points), its sources beside them; its bookkeeping is vectorised, so it costs seconds at 10^6
points, where the real chunks cost hours.
"""

import os
import sys
import tempfile
from collections import deque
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
# or a round of the walks' lanes (``batches.WALK_LANES``, two walks per point). A wave's steps of 9-16 points ran
# in one chunk, one worker idle while it walked (18 s of the paper grid's 150 s on 2 workers).
MIN_SHARE = 8
# Orbits of period 8, the longest the walks tell apart, are walked from, not tracked: its window
# in a period-doubling cascade is narrower than a cell of the paper's grid, and each Newton
# iteration of its tracking costs 8 steps of the map with their Jacobians. On that grid the 64
# period-8 orbits tracked arrived stable at none of their neighbours, in 14 % of the atlas's time,
# and the walks found all 28 of its period-8 gaits (docs/performance.md, "Atlas throughput").
UNTRACKED_PERIOD = 8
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


def warm_up(kind: str, walker: Params, n_iter: int = 2) -> dict:
    """Load or compile the programs of ``kind`` chunks in this process, by solving one chunk of
    one point of that kind at the scalar ``walker`` from ``search.default_start`` (the step
    counts are traced, so the programs are those of any chunk, whatever ``n_iter``); returns the
    chunk's outputs. ``sweep`` runs one in each worker before the first wave, so that the
    workers' start (spawning, imports, programs) comes first and each program is compiled by
    one worker, not by each in turn on the first wave's critical path; the settle worker's is
    the seed's walk (``sweep``)."""
    from .search import default_start

    fields = _rows_of(walker, 1)
    q = default_start(walker)[None]
    return solve_chunk(kind, q, np.ones(1, np.int64), fields, fields, walker.mode, n_iter, walker.pushoff_timing)


def _stable_seed(out: dict):
    """``(q, period)`` of a one-point chunk's outputs where they hold a stable gait, else None."""
    if stable_mask(out)[0]:
        return np.asarray(out["q"][0], np.float64), int(out["period"][0])
    return None


# Chunks submitted ahead of the one being merged: enough that the workers never wait for the host,
# few enough that a wave of a 10^6-point grid does not hold every chunk's inputs and outputs at once.
IN_FLIGHT = 64


def _grids(shape: tuple, folder) -> dict:
    """The atlas's result grids (``OUTPUTS``, ``attempts``, ``searched``): ``status`` -1 (not
    computed yet), the rest zero. With a store ``folder`` each is a memory-mapped file in it
    (``_mapped``), so that the grids live in the page cache, which the system can write out, not
    in the process's own memory; where that fails (no space, no memory maps on that file system)
    they are kept in memory, said once on stderr."""
    kinds = {name: np.float64 for name in OUTPUTS} | {"status": np.int64, "period": np.int64}
    kinds |= {"pushoff_class": np.int64, "attempts": np.int64, "searched": bool}
    shapes = {name: shape + ((3,) if name == "q" else ()) for name in kinds}
    grids = None
    if folder is not None:
        try:
            grids = {name: _mapped(folder, name, shapes[name], dtype) for name, dtype in kinds.items()}
        except OSError as error:
            print(f"store: the result grids are kept in memory, not in {folder} ({error})", file=sys.stderr)
    if grids is None:
        grids = {name: np.zeros(shapes[name], dtype) for name, dtype in kinds.items()}
    grids["status"][...] = -1
    return grids


def _mapped(folder, name: str, shape: tuple, dtype) -> np.ndarray:
    """A zeroed array in a new file of ``folder``, memory-mapped. Its blocks are allocated at once
    (``posix_fallocate``), so that a full disk fails here, not as a bus error at a later write;
    the file is unlinked at once where the system allows (POSIX: the mapping outlives the name,
    so a killed sweep leaves nothing behind; elsewhere it is a stale temporary of ``files.py``)."""
    fd, path = tempfile.mkstemp(dir=folder, prefix=f".grid-{name}.", suffix=".tmp.npy")
    os.close(fd)
    try:
        grid = np.lib.format.open_memmap(path, mode="w+", dtype=dtype, shape=shape)
        if hasattr(os, "posix_fallocate"):
            with open(path, "rb+") as f:
                os.posix_fallocate(f.fileno(), 0, os.fstat(f.fileno()).st_size)
    finally:
        try:
            os.unlink(path)
        except OSError:  # (Windows) still open: removed later, once stale
            pass
    return grid


def _nearest(points: np.ndarray, candidates: np.ndarray, block: int = 4096) -> np.ndarray:
    """For each of ``points`` (n, d) the row of ``candidates`` (m, d) at the least Euclidean
    distance, the first such row on ties (integer grid indices, so distances compare exactly),
    ``block`` points at a time."""
    from scipy.spatial import cKDTree

    tree = cKDTree(candidates)
    out = np.empty(len(points), np.int64)
    for lo in range(0, len(points), block):
        at = points[lo : lo + block]
        distance, _ = tree.query(at)
        # Grid distances are square roots of integers, so the next larger one is at least
        # 1/(2 sqrt(D + 1)) away: well above the slack.
        squared = np.rint(distance**2).astype(np.int64)
        for i, near in enumerate(tree.query_ball_point(at, distance + 1e-6)):
            near = np.asarray(near, np.int64)
            out[lo + i] = near[np.sum((candidates[near] - at[i]) ** 2, axis=1) == squared[i]].min()
    return out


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
    ``attempts`` and ``searched``; with ``store``, memory-mapped files in it (``_grids``), so the
    process's own memory holds only the current wave (its indices and states, about 100 bytes a
    point of it) and at most ``IN_FLIGHT`` chunks. ``workers``: how many chunks the executor runs at once.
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

    total = int(np.prod(shape))
    result = _grids(shape, store)
    # The same grids flat: a wave is an array of flat indices (row-major, so sorting them sorts
    # the points as tuples), its sources too, seeds as -1 - (their place in ``seeds``).
    grid = {name: a.reshape((total,) + a.shape[len(shape) :]) for name, a in result.items()}
    seed_q = np.array([np.asarray(q, np.float64) for q, _ in seeds.values()]).reshape(len(seeds), 3)
    seed_period = np.array([int(p) for _, p in seeds.values()], np.int64)
    seed_points = np.array([np.ravel_multi_index(ij, shape) for ij in seeds], np.int64)
    done = 0  # points with a result, plus points searched (progress)
    bar = None
    if progress is True:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, unit="point", desc="atlas", smoothing=0.1)

        def progress(done, work):
            bar.total = work
            bar.update(done - bar.n)

    elif not callable(progress):
        progress = None  # False or None: no progress report

    def coordinates(points):  # flat indices -> (n, ndim) grid indices
        return np.stack(np.unravel_index(points, shape), axis=1).astype(np.int64)

    def point_fields(points):
        fields = _rows_of(base, len(points))
        for n, v, i in zip(names, values, np.unravel_index(points, shape)):
            fields[n] = v[i]
        return fields

    def counted(points):
        return int(np.sum(grid["status"][points] >= 0) + np.sum(grid["searched"][points]))

    to_search = 0  # points given to the search so far (progress)

    def run_chunks(wave, kind, points, groups, inputs, merge, size=chunk_size):
        """Solve the grid points ``points`` (flat indices) in chunks of ``kind`` tasks
        (``solve_chunk``) cut from ``groups`` (arrays of places in ``points``), each chunk loaded
        from the store when it holds it; ``inputs(places) -> (qs, periods, source points)``;
        ``merge(places, out)`` takes each chunk's outputs, in order."""
        chunks = []
        for places in groups:
            # Each group in at least one chunk per worker: continuation waves are often smaller
            # than a chunk, and the workers should share the costly groups.
            n_chunks = max(-(-len(places) // size), min(workers, -(-len(places) // MIN_SHARE)))
            chunks += np.array_split(places, n_chunks)
        # A chunk file holds its grid points too, so that it is read only as those points' results.
        keys = OUTPUTS + EXTRA_OUTPUTS[kind] + ("points",)
        pending = deque()

        def finish():
            nonlocal done
            places, path, at, out, future = pending.popleft()
            if future is not None:
                out = future.result()
                if path is not None:
                    save_chunk(path, {**out, "points": at})
            before = counted(points[places])
            merge(places, out)
            done += counted(points[places]) - before
            if progress is not None:
                progress(done, total + to_search)

        for c, places in enumerate(chunks):
            path, at, out = None, None, None
            if store is not None:
                path = store / f"{key}-wave{wave:04d}-{kind}{c:04d}.npz"
                at = coordinates(points[places])  # the chunk file's "points", checked when loaded
                out = load_chunk(path, keys, len(places), {"points": at})
            if out is not None:
                pending.append((places, path, at, out, None))
            else:
                qs, periods, sources = inputs(places)
                task = (
                    kind,
                    qs,
                    periods,
                    point_fields(sources),
                    point_fields(points[places]),
                    base.mode,
                    n_iter,
                    base.pushoff_timing,
                )
                pending.append((places, path, at, None, executor.submit(solve_chunk, *task)))
            if len(pending) > IN_FLIGHT:
                finish()
        while pending:
            finish()

    def keep(points, out, rows):
        """Take the outputs ``rows`` of ``out`` for ``points`` (the same length), where no gait is yet."""
        new = grid["status"][points] != Status.OK
        for name in OUTPUTS:
            grid[name][points[new]] = out[name][rows[new]]

    def run_wave(wave, targets, sources, kind):
        """``targets``: the wave's points; ``sources``: where each one's orbit is continued from
        (kinds "continue" and "bridge": the latter walks from the source's orbit without
        tracking it), unused for kind "search"."""
        nonlocal to_search
        if kind == "search":
            points = np.sort(targets)

            def merge_search(places, out):
                grid["searched"][points[places]] = True
                # A point the search found nothing at keeps the code continuation gave it.
                rows = np.flatnonzero(out["found"] | (grid["status"][points[places]] < 0))
                keep(points[places[rows]], out, rows)

            blank = lambda places: (np.zeros((len(places), 3)), np.ones(len(places), np.int64), points[places])  # noqa: E731
            # find_gait runs point by point, so small chunks cost nothing in speed and report
            # progress (and reach the store) every few points.
            to_search += len(points)
            groups = [np.arange(len(points))]
            run_chunks(wave, "search", points, groups, blank, merge_search, size=min(chunk_size, MIN_SHARE))
            return

        # The (state, period) of the orbit continued to each target, and the walker it belongs to.
        seeded = sources < 0
        seed = np.where(seeded, -1 - sources, 0)
        solved = np.where(seeded, 0, sources)
        q = np.where(seeded[:, None], seed_q[seed], grid["q"][solved])
        period = np.where(seeded, seed_period[seed], grid["period"][solved])
        walker = np.where(seeded, targets, sources)
        # Step 1, tracking, chunked per period of the orbit followed (its cost grows with the
        # period, and the blocks of a period are vmapped together), the longest periods first so
        # that they start first; step 2, the walks, for every point of the wave where the orbit
        # did not arrive stable, chunked afresh so that the wave's walks share blocks and workers.
        order = np.lexsort((targets, -period))
        untracked = np.zeros(len(targets), bool)  # where the orbit did not arrive stable
        start = q.copy()  # where step 2 begins

        def merge_track(places, out):
            grid["attempts"][targets[places]] += 1
            arrived = out["status"] == Status.OK
            keep(targets[places[arrived]], out, np.flatnonzero(arrived))
            untracked[places[~arrived]] = True
            start[places[~arrived]] = out["start"][~arrived]

        # Walked from the source's orbit without tracking it: every point of a bridging wave,
        # and the orbits of the untracked period.
        walked = (kind == "bridge") | (period >= UNTRACKED_PERIOD)
        grid["attempts"][targets[walked]] += 1
        untracked[walked] = True
        by_period = [order[period[order] == p] for p in np.unique(period[~walked])[::-1]]
        track = lambda places: (q[places], period[places], walker[places])  # noqa: E731
        run_chunks(wave, "track", targets, by_period, track, merge_track)
        rest = order[untracked[order]]
        if len(rest):
            settle = lambda places: (start[places], None, targets[places])  # noqa: E731
            merge_settle = lambda places, out: keep(targets[places], out, np.arange(len(places)))  # noqa: E731
            run_chunks(wave, "settle", targets, [rest], settle, merge_settle)

    offsets = [np.array(step) - 1 for step in np.ndindex(*(3,) * len(shape)) if any(s != 1 for s in step)]

    def next_wave(solved):
        """Every neighbour (8-way) of the points ``solved`` (in order) without a gait and tried
        fewer than twice, continued from the first of ``solved`` next to it (in the offsets'
        order around each): (targets in the order found, their sources)."""
        at = coordinates(solved)
        found, source, rank = [], [], []
        for o, offset in enumerate(offsets):
            nb = at + offset
            inside = np.all((nb >= 0) & (nb < np.array(shape)), axis=1)
            flat = np.ravel_multi_index(tuple(nb[inside].T), shape)
            open_ = (grid["status"][flat] != Status.OK) & (grid["attempts"][flat] < 2)
            found.append(flat[open_])
            source.append(solved[inside][open_])
            rank.append(np.flatnonzero(inside)[open_] * len(offsets) + o)
        found, source, rank = (np.concatenate(a).astype(np.int64) for a in (found, source, rank))
        by_rank = np.argsort(rank)
        _, first = np.unique(found[by_rank], return_index=True)
        pick = by_rank[np.sort(first)]
        return found[pick], source[pick]

    wave, kind = 0, "continue"
    targets, sources = seed_points, -1 - np.arange(len(seeds), dtype=np.int64)
    while len(targets):
        run_wave(wave, targets, sources, kind)
        wave += 1
        targets, sources = next_wave(targets[grid["status"][targets] == Status.OK])
        kind = "continue"
        if len(targets):
            continue
        solved = np.flatnonzero(grid["status"] == Status.OK)
        untried = np.flatnonzero(grid["attempts"] == 0)
        if len(untried) and len(solved):
            # A bridging wave: every point no wave reached walks from the nearest solved point's
            # orbit; the waves then go on from what it solved (regions cut off by a band without
            # gaits). Tracking those orbits across the band failed at every one of the paper
            # grid's 4,428 such points and took 42 % of its atlas (docs/performance.md, "Atlas throughput").
            targets, kind = untried, "bridge"
            sources = solved[_nearest(coordinates(untried), coordinates(solved))]
        elif len(untried):
            # No gait anywhere yet, so nothing to continue from: every point no wave reached
            # walks from the state of the nearest seed, and so gets a code of its own.
            targets = untried
            sources = -1 - _nearest(coordinates(untried), coordinates(seed_points))
        elif search:
            # The last resort, what ``tcaacg walk`` does, at every point still without a gait.
            targets = np.flatnonzero((grid["status"] != Status.OK) & ~grid["searched"])
            sources, kind = np.zeros_like(targets), "search"
    if bar is not None:
        bar.close()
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

    ``scalars``: the walker's other fields (defaults otherwise). The seed is the stable gait
    that a settle chunk (``attractors_batch``, what a wave does at a point) finds from
    ``search.default_start`` at the grid point nearest the centre; where it finds none, the gait
    ``find_gait`` finds there, trying the three points nearest the centre, then points a
    quarter, a half and three quarters of the way out (basins are small, so the coarse search
    misses some walking points). ``workers > 1`` runs chunks in that many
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
    try:
        # The seed first walks from the default start at the centre as any point of a wave does
        # (a settle chunk), in the programs the waves use: with workers, that walk is the settle
        # worker's warm-up, so this process compiles nothing (``find_gait``'s own programs cost
        # it 45 s from a cold cache, beside the workers compiling theirs).
        seed = cells[0]
        if log is not None:
            log("seed: walking from the default start at " + _cell_text(names, axes, seed))
        if workers > 1:
            kinds = [WARM_UP_KINDS[w % len(WARM_UP_KINDS)] for w in range(workers)]
            warm_ups = [executor.submit(warm_up, kind, walker(seed), n_iter) for kind in kinds]
            found = _stable_seed(warm_ups[kinds.index("settle")].result())
        else:
            found = _stable_seed(warm_up("settle", walker(seed), n_iter))
        if found is None:
            # find_gait at the three cells nearest the centre, then every quarter of the grid, each once.
            for seed in dict.fromkeys(cells[:3] + cells[quarter::quarter]):
                if log is not None:
                    log("seed: searching a gait at " + _cell_text(names, axes, seed))
                gait = find_gait(walker(seed))
                if gait.status == "ok":
                    found = (np.asarray(gait.fixed_point), gait.period)
                    break
            else:
                raise ValueError(
                    "no gait found near the grid centre to continue from; choose ranges around a walking point"
                )
        base = walker(seed)
        result = atlas(
            base,
            axes,
            {seed: found},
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


def _cell_text(names, axes, cell) -> str:
    return ", ".join(f"{n}={axes[n][i]:g}" for n, i in zip(names, cell))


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
    """Grid points with a stable gait of any period (status OK, lambda_max < 1), of an atlas
    dataset or of a chunk's outputs (``solve_chunk``)."""
    return (np.asarray(ds["status"]) == Status.OK) & (np.asarray(ds["max_abs_eig"]) < 1)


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
