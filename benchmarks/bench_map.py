"""Poincare-map throughput: the jitted, vmapped JAX map against the plain scipy reference
(tests/reference_scipy.py) at the same tolerance, measured in the same run.

    python benchmarks/bench_map.py [--sizes 1,100,1000,10000] [--scipy-points 200]

Points: walkers around the paper's p2 (k 100 +- 10, r0 0.11 +- 0.02, trig -0.25 +- 0.15)
started near its gait, so batches mix walking and failing steps as sweeps do.
"""

import argparse
import os
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from reference_scipy import reference_step  # noqa: E402

import tcaacg_jax as tc  # noqa: E402

RTOL, ATOL = 1e-11, 1e-12  # the package default
Q_GAIT = np.array([1.30770182, 0.55011335, 0.75107535])


def points(n, seed=0):
    rng = np.random.default_rng(seed)
    p = tc.Params(
        k=100 + rng.uniform(-10, 10, n), r0=0.11 + rng.uniform(-0.02, 0.02, n), trig=-0.25 + rng.uniform(-0.15, 0.15, n)
    )
    q = Q_GAIT + rng.normal(0, [0.03, 0.005, 0.1], (n, 3))
    return jnp.asarray(q), p


def best_of(f, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return min(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="1,100,1000,10000")
    ap.add_argument("--scipy-points", type=int, default=200)
    args = ap.parse_args()
    config = tc.SolverConfig(rtol=RTOL, atol=ATOL)
    batched = jax.jit(lambda q, p: tc.map_batch(q, p, config))
    print("tc.map_batch: vmap over chunks of 128 (lax.map)")
    print(f"machine: {os.cpu_count()} cores; JAX {jax.__version__} on {jax.devices()[0].platform}; rtol {RTOL} atol {ATOL}")

    q, p = points(args.scipy_points, seed=1)
    t = time.perf_counter()
    statuses = []
    for i in range(args.scipy_points):
        pi = p[i]
        pd = {n: float(getattr(pi, n)) for n in ("m_b", "l", "g", "b", "k", "r0", "trig", "slope", "energy")}
        statuses.append(reference_step(np.asarray(q[i]), dict(pd, mode="spring"), rtol=RTOL, atol=ATOL)["status"])
    scipy_rate = args.scipy_points / (time.perf_counter() - t)
    print(f"scipy reference (solve_ivp DOP853, 1 core): {scipy_rate:8.1f} maps/s over {args.scipy_points} points "
          f"({statuses.count('ok')} walked)")

    for n in (int(s) for s in args.sizes.split(",")):
        q, p = points(n)
        t = time.perf_counter()
        compiled = batched.lower(q, p).compile()
        compile_s = time.perf_counter() - t
        run = lambda: jax.block_until_ready(compiled(q, p))  # noqa: E731
        run()
        seconds = best_of(run, 3 if n >= 1000 else 10)
        _, info = compiled(q, p)
        ok = float(np.mean(np.asarray(info.status) == 0))
        steps = np.asarray(info.solver_steps)
        rate = n / seconds
        print(f"JAX batch {n:6d}: {rate:10.1f} maps/s  ({rate / scipy_rate:6.1f}x scipy)  walked {ok:.0%}  "
              f"solver steps/map mean {steps.mean():.1f} max {steps.max()}  (lockstep cost {steps.max() / steps.mean():.2f}x)")
        print(f"JAX compile, batch {n:6d}: {compile_s:.1f} s")


if __name__ == "__main__":
    main()
