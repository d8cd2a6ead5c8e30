"""Gait-atlas throughput: the default k = 100 atlas (161 x 91 points, paper Fig. 3) on every
core, and fixed points per second of the JAX attractor search against a plain scipy baseline
running the same search (solve_ivp map from tests/reference_scipy.py, finite-difference
Jacobians, same tolerances), measured on a sample of the atlas's own points in the same run.

    python benchmarks/bench_atlas.py [--r0 0:0.16:161 --trig -0.6:0.3:91] [--workers 2]
                                     [--sizes 32,128,512] [--scipy-points 12] [--atlas FILE.nc] [--atlas-only]

``--atlas FILE.nc`` reuses a saved atlas (its wall time is then not measured) for the sample;
``--no-search`` times the atlas without its ``find_gait`` search (continuation only); ``--store
DIR`` passes a chunk store to it (a killed run resumes there); ``--atlas-only`` stops after the
atlas (its time and memory: how memory grows with the grid). It also reports the atlas's
peak memory (its process tree, sampled from /proc: ``memory.py``) and the XLA compile seconds of
each program of a 3 x 3 atlas. What limits the figure: the waves' barriers (a wave waits for its
slowest chunk), the lockstep of the walks' vmapped blocks (tracking's queues refill their lanes, but
a queue still ends with its slowest orbit), and ``find_gait`` at every point left
without a gait (a serial search per point).

The sample: grid points in the order of a random permutation, each started from the fixed
point of its solved neighbour, as the atlas's continuation does.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from unittest import mock

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))
from reference_scipy import reference_step  # noqa: E402

RTOL, ATOL = 1e-11, 1e-12  # the package default
N_ITER, DETECT_TOL, TOL, NEWTON_ITER, NEWTON_STEPS, PERIODS = 120, 1e-4, 1e-9, 8, 4, (1, 2, 4, 8)


# ---------------------------------------------------------------- the scipy baseline search
def step(q, p):
    out = reference_step(q, p, rtol=RTOL, atol=ATOL)
    return (out["q_next"], out) if out["status"] == "ok" else (None, out)


def _walk(q, p, n):
    states, infos = [np.asarray(q, float)], []
    for _ in range(n):
        q_next, out = step(states[-1], p)
        if q_next is None:
            return states, infos, False
        states.append(q_next)
        infos.append(out)
    return states, infos, True


def _jacobian(q, p, h=1e-6):
    """Forward-difference Jacobian of one step (None if a perturbed step fails)."""
    q0, _ = step(q, p)
    if q0 is None:
        return None
    columns = []
    for i in range(3):
        dq = np.zeros(3)
        dq[i] = h
        qi, _ = step(q + dq, p)
        if qi is None:
            return None
        columns.append((qi - q0) / h)
    return np.stack(columns, axis=1)


def scipy_attractor(q0, p):
    """The attractor search of ``tcaacg_jax.attractors_batch`` in numpy/scipy: Newton for period
    1 (finite-difference Jacobian, backtracking); if that gives no stable gait, two walks from
    either side of Newton's point along its least stable eigenvector, period detection,
    finite-difference Jacobian product and chord-Newton polish. Returns (status, period)."""
    q = np.asarray(q0, float)
    res = None
    for _ in range(NEWTON_ITER):
        q1, _ = step(q, p)
        jac = _jacobian(q, p)
        if q1 is None or jac is None:
            break
        res = q1 - q
        if np.max(np.abs(res)) <= TOL:
            break
        dq = np.linalg.solve(jac - np.eye(3), -res)
        for scale in (1, 1 / 2, 1 / 4, 1 / 8, 1 / 16):
            trial, _ = step(q + scale * dq, p)
            if trial is not None and np.max(np.abs(trial - q - scale * dq)) < np.max(np.abs(res)):
                q = q + scale * dq
                break
        else:
            break
    jac = _jacobian(q, p)
    converged = res is not None and jac is not None and np.max(np.abs(step(q, p)[0] - q)) <= TOL
    if converged and np.max(np.abs(np.linalg.eigvals(jac))) < 1:
        return "ok", 1
    centre = q if converged else np.asarray(q0, float)
    jac = _jacobian(centre, p)
    if jac is None:
        v = np.array([1.0, 0.0, 0.0])
    else:
        w, vectors = np.linalg.eig(jac)
        v = np.real(vectors[:, np.argmax(np.abs(w))])
        v /= np.linalg.norm(v)
    first = None
    for start in (centre + 1e-4 * v, centre - 1e-4 * v):
        found = _settle(start, p)
        if found[0] == "ok" and found[2] < 1:
            return found[:2]
        first = first or found
    return first[:2]


def _settle(start, p):
    states, _, walked = _walk(start, p, N_ITER)
    if not walked:
        return "fail", 0, np.inf
    tail = np.array(states[-17:])
    period = next((P for P in PERIODS if np.max(np.abs(tail[-P:] - tail[-2 * P : -P])) <= DETECT_TOL), 0)
    if not period:
        return "aperiodic", 0, np.inf
    product = np.eye(3)
    for x in tail[-1 - period : -1]:
        jac = _jacobian(x, p)
        if jac is None:
            return "aperiodic", 0, np.inf
        product = jac @ product
    q = tail[-1 - period]
    for _ in range(NEWTON_STEPS + 1):
        orbit, _, ok = _walk(q, p, period)
        if not ok:
            return "aperiodic", 0, np.inf
        res = orbit[-1] - q
        if np.max(np.abs(res)) <= TOL:
            return "ok", period, np.max(np.abs(np.linalg.eigvals(product)))
        q = q + np.linalg.solve(product - np.eye(3), -res)
    return "aperiodic", 0, np.inf


# ---------------------------------------------------------------- measurements
COMPILE_GRID = {"r0": (0.105, 0.11, 0.115), "trig": (-0.26, -0.25, -0.24)}  # 3 x 3 around p2


def program_compile_times(tc) -> list[tuple[str, float]]:
    """(program, seconds) for every XLA compilation of a 3 x 3 atlas around p2 (seed search,
    continuation, walks), in this process with no persistent cache, so each program of the
    atlas is compiled here once; largest first. Only XLA's backend compilation is counted:
    tracing and lowering come on top (``first call`` lines)."""
    import jax

    times = []

    def listen(event, seconds, **kwargs):
        if event == "/jax/core/compile/backend_compile_duration":
            times.append((str(kwargs.get("fun_name", "?")), seconds))

    jax.monitoring.register_event_duration_secs_listener(listen)
    # Without the saved programs: loaded from an export, every program is named ``call``.
    try:
        with mock.patch.dict(os.environ, {"TCAACG_SAVED_PROGRAMS": "0"}):
            tc.sweep(COMPILE_GRID, {"k": 100.0}, progress=False)
    finally:
        jax.monitoring.unregister_event_duration_listener(listen)
    return sorted(times, key=lambda t: -t[1])


def sample(ds, n, seed=0):
    """(starts (n, 3), params dict of (n,) arrays, grid indices): random grid points, each
    started from a solved neighbour's fixed point."""
    from tcaacg_jax.model.params import PARAMETER_FIELDS as FIELDS

    status, q = ds["status"].values, ds["fixed_point"].values
    shape = status.shape
    rng = np.random.default_rng(seed)
    picked, starts = [], []
    for flat in rng.permutation(status.size):
        i, j = np.unravel_index(flat, shape)
        nbs = [(i + a, j + b) for a in (-1, 0, 1) for b in (-1, 0, 1) if (a or b)]
        nbs = [ij for ij in nbs if 0 <= ij[0] < shape[0] and 0 <= ij[1] < shape[1] and status[ij] == 0]
        if nbs:
            picked.append((i, j))
            starts.append(q[nbs[0]])
        if len(picked) == n:
            break
    dims = ds["status"].dims
    fields = {f: np.full(len(picked), float(ds.attrs[f])) for f in FIELDS if f in ds.attrs}
    for d, axis in zip(dims, zip(*picked)):
        fields[d] = ds[d].values[list(axis)]
    return np.array(starts), fields, picked


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--r0", default="0:0.16:161")
    ap.add_argument("--trig", default="-0.6:0.3:91")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--sizes", default="32,128,512")
    ap.add_argument("--scipy-points", type=int, default=12)
    ap.add_argument("--atlas", default=None, help="reuse this atlas file instead of computing one")
    ap.add_argument(
        "--no-search", action="store_true", help="pass --no-search to the atlas command (continuation only)"
    )
    ap.add_argument("--store", default=None, help="pass --store DIR to the atlas command (chunks streamed to DIR)")
    ap.add_argument("--core", type=int, default=None, help="pin the JAX and scipy rates to this core (default: lowest)")
    ap.add_argument(
        "--atlas-only",
        action="store_true",
        help="time the atlas and report its memory only (no compile times or rates)",
    )
    args = ap.parse_args()

    import xarray as xr
    from memory import TreeMemory

    print(f"machine: {os.cpu_count()} cores")
    if args.atlas is None:
        out = ROOT / "benchmarks" / "bench_atlas_k100.nc"
        cmd = [sys.executable, "-m", "tcaacg_jax.cli", "atlas", "--k", "100", f"--r0={args.r0}", f"--trig={args.trig}"]
        cmd += ["--workers", str(args.workers), "-o", str(out)] + (["--store", args.store] if args.store else [])
        cmd += ["--no-search"] if args.no_search else []
        # A compilation cache of its own, empty: compilation is part of the figure.
        env = dict(os.environ, TCAACG_CACHE=tempfile.mkdtemp(prefix="bench_atlas_cache_"))
        t = time.perf_counter()
        process = subprocess.Popen(cmd, env=env)
        with TreeMemory(process.pid) as memory:
            if process.wait():
                sys.exit(f"bench_atlas: the atlas command failed (exit {process.returncode})")
        wall = time.perf_counter() - t
        ds = xr.load_dataset(out)
        print(
            f"atlas {args.r0} x {args.trig}: {ds['status'].size} points in {wall:.0f} s wall on {args.workers} "
            f"workers, compile included ({ds['status'].size / wall:.1f} points/s)"
        )
        print(f"atlas memory: {memory.line()}")
    else:
        ds = xr.load_dataset(args.atlas)
    ok = ds["status"].values == 0
    print(f"atlas: {int(ok.sum())} of {ok.size} points walk; attempts per point {ds['attempts'].values.mean():.2f}")
    if args.atlas_only:
        return

    # The full atlas above ran on every core; the rates below are per core.
    from pinning import pin_to_one_core

    print(pin_to_one_core(args.core))
    import jax
    import jax.numpy as jnp

    import tcaacg_jax as tc

    t = time.perf_counter()
    compiled = program_compile_times(tc)
    print(
        f"compile, a 3 x 3 atlas around p2 from an empty cache: {len(compiled)} programs, "
        f"{sum(c for _, c in compiled):.0f} s of XLA compilation in {time.perf_counter() - t:.0f} s wall (one core)"
    )
    for name, seconds in compiled:
        if seconds >= 1:
            print(f"  compile {seconds:6.1f} s  {name}")

    sizes = [int(s) for s in args.sizes.split(",")]
    starts, fields, _ = sample(ds, max(sizes + [args.scipy_points]))
    rates, statuses = {}, None
    for n in sorted(sizes):
        q, p = jnp.asarray(starts[:n]), tc.Params(**{f: v[:n] for f, v in fields.items()})
        t = time.perf_counter()
        jax.block_until_ready(tc.attractors_batch(q, p, N_ITER))
        first = time.perf_counter() - t
        t = time.perf_counter()
        a = jax.block_until_ready(tc.attractors_batch(q, p, N_ITER))
        seconds = time.perf_counter() - t
        rates[n] = n / seconds
        statuses = np.asarray(a.status)
        print(
            f"JAX attractors_batch {n:4d} points: {rates[n]:7.1f} points/s on 1 process "
            f"(first call {first:.1f} s: compile {first - seconds:.1f} s); walk {float(np.mean(np.asarray(a.status) == 0)):.0%}"
        )

    m = args.scipy_points
    t = time.perf_counter()
    results = [
        scipy_attractor(starts[i], dict({f: float(v[i]) for f, v in fields.items()}, mode="spring")) for i in range(m)
    ]
    scipy_rate = m / (time.perf_counter() - t)
    same = sum((r[0] == "ok") == (s == 0) for r, s in zip(results, statuses[:m]))
    print(
        f"scipy baseline: {scipy_rate:.2f} points/s on 1 core over {m} points "
        f"({sum(r[0] == 'ok' for r in results)} walk; JAX agrees on walk/no-walk at {same} of {m})"
    )
    for n, rate in rates.items():
        print(f"ratio, batch {n}: {rate / scipy_rate:.0f}x scipy per core")


if __name__ == "__main__":
    main()
