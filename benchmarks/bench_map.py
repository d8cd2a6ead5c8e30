"""Poincare-map throughput per CPU core: the jitted, batched JAX map (``tc.map_batch``) with the
default solver (``rk.Dopri8``, unrolled stages) compiled as the package has XLA compile it (its
elemental emitters, ``hybrid/programs.py``) and with XLA's default fusion emitters, and with
``diffrax.Dopri8`` (the previous default), against the plain scipy reference
(tests/reference_scipy.py, solve_ivp DOP853) at the same tolerance, all measured in the same run on
the same points.

    python benchmarks/bench_map.py [--sizes 1,100,1000,10000] [--scipy-points 200] [--core 0]
    python benchmarks/bench_map.py --limits [--sizes 4096] [--core 0]

Points: walkers around the paper's p2 (k 100 +- 10, r0 0.11 +- 0.02, trig -0.25 +- 0.15) started
near its gait, so batches mix walking and failing steps as sweeps do. One set of max(sizes)
points is drawn; a batch of n is its first n points, and the scipy rate is taken on the first
``--scipy-points`` of them (scipy's cost per map does not depend on a batch). The process is
pinned to one core and XLA to one thread (set before jax is imported), so maps/s are per core.
Compile times are without the persistent compilation cache.

``--limits`` measures what limits the default solver's rate instead, on the first max(sizes) points,
in the same process: the same points in chunks of 64 against the default 128 (a chunk's solver
iterations cost a fixed overhead, ``a``, plus arithmetic per lane, ``b``: with ``r = rate(64) /
rate(128)``, ``a / b = 128 (1 - r) / (2 r - 1)`` lanes, and the overhead's share of a chunk of 128 is
``a / (a + 128 b)``), and the points sorted by (status, solver steps) against the order drawn (the
share of the time lanes wait in lockstep for the slowest of their chunk, at most; every result is
the same bit for bit, reordered).
"""

import argparse
import sys
import time
from pathlib import Path

_parser = argparse.ArgumentParser()
_parser.add_argument("--sizes", default="1,100,1000,10000")
_parser.add_argument("--scipy-points", type=int, default=200)
_parser.add_argument("--core", type=int, default=0, help="the CPU core to pin the process to")
_parser.add_argument("--limits", action="store_true", help="measure what limits the rate (module docstring)")
ARGS = _parser.parse_args()
sys.path.insert(0, str(Path(__file__).resolve().parent))
from map_points import points  # noqa: E402
from pinning import pin_to_one_core  # noqa: E402

PINNED = pin_to_one_core(ARGS.core)

import diffrax
import equinox._errors
import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from reference_scipy import reference_step

import tcaacg_jax as tc
from tcaacg_jax.model.params import PARAMETER_FIELDS

RTOL, ATOL = 1e-11, 1e-12  # the package default
BASELINE = "diffrax.Dopri8"
DEFAULT = tc.SolverConfig(rtol=RTOL, atol=ATOL)
# name: (solver settings, compiler options); the baseline first: each row's speed-up over it is a
# same-run ratio.
SOLVERS = {
    BASELINE: (tc.SolverConfig(solver=diffrax.Dopri8(), rtol=RTOL, atol=ATOL), {}),
    "rk.Dopri8, XLA's fusion emitters": (DEFAULT, {"xla_cpu_use_fusion_emitters": True}),
    "rk.Dopri8 (default), elemental emitters": (DEFAULT, {}),
}


def timed(f):
    """(wall, CPU) seconds of ``f()``; on a shared machine the process's CPU time is the cost per core."""
    wall, cpu = time.perf_counter(), time.process_time()
    f()
    return time.perf_counter() - wall, time.process_time() - cpu


def scipy_rate(q, p, repeats=3):
    """Maps per (wall, CPU) second of the scipy reference, one point after another (best of
    ``repeats`` passes over the points), and the statuses."""
    pds = [{n: float(getattr(p[i], n)) for n in PARAMETER_FIELDS} for i in range(q.shape[0])]
    statuses = []

    def run():
        statuses[:] = [
            reference_step(np.asarray(q[i]), dict(pd, mode="spring"), rtol=RTOL, atol=ATOL)["status"]
            for i, pd in enumerate(pds)
        ]

    runs = [timed(run) for _ in range(repeats)]
    return q.shape[0] / min(w for w, _ in runs), q.shape[0] / min(c for _, c in runs), statuses


def jax_rate(config, options, q, p):
    """Maps per (wall, CPU) second of the batched map compiled with ``options`` (best of several
    runs), (wall, CPU) seconds to trace and compile it, StepInfo."""
    compiled = []
    program = jax.jit(lambda q, p: tc.map_batch(q, p, config), compiler_options=options)
    compile_s = timed(lambda: compiled.append(program.lower(q, p).compile()))
    compiled = compiled[0]
    info = jax.block_until_ready(compiled(q, p))[1]
    runs = [timed(lambda: jax.block_until_ready(compiled(q, p))) for _ in range(3 if q.shape[0] >= 1000 else 10)]
    return q.shape[0] / min(w for w, _ in runs), q.shape[0] / min(c for _, c in runs), compile_s, info


def limits(n):
    """Print the chunk and lockstep measurements of ``--limits`` on the first ``n`` points."""
    q, p = points(n)

    def program(chunk):
        return jax.jit(lambda q, p: tc.map_batch(q, p, DEFAULT, chunk=chunk)).lower(q, p).compile()

    def rate(compiled, q, p):
        out = jax.block_until_ready(compiled(q, p))
        return n / min(timed(lambda: jax.block_until_ready(compiled(q, p)))[1] for _ in range(3)), out

    default = program(128)
    r128, out = rate(default, q, p)
    r64, _ = rate(program(64), q, p)
    r = r64 / r128
    lanes = 128 * (1 - r) / (2 * r - 1)
    print(
        f"{n:,} points, one core: chunks of 128 {r128:,.0f} maps/s, of 64 {r64:,.0f} ({r:.2f}x): a chunk's fixed cost "
        f"per solver iteration is that of {lanes:.0f} lanes' arithmetic, {lanes / (lanes + 128):.0%} of a chunk of 128"
    )
    steps, status = np.asarray(out[1].solver_steps), np.asarray(out[1].status)
    order = np.lexsort((steps, status))
    qs = q[order]
    ps = jax.tree_util.tree_map(lambda x: x[order] if np.ndim(x) and np.shape(x)[0] == n else x, p)
    r_sorted, out_sorted = rate(default, qs, ps)
    same = np.array_equal(np.asarray(out_sorted[0]), np.asarray(out[0])[order], equal_nan=True)
    print(
        f"sorted by (status, solver steps): {r_sorted:,.0f} maps/s against {r128:,.0f} as drawn ({r_sorted / r128:.2f}x): "
        f"lanes wait in lockstep for at most {1 - r128 / r_sorted:.0%} of the time; the same results: {same}"
    )


def main():
    sizes = [int(s) for s in ARGS.sizes.split(",")]
    if ARGS.limits:
        limits(max(sizes))
        return
    k = ARGS.scipy_points
    q_all, p_all = points(max(sizes + [k]))
    print(PINNED)
    print(
        f"JAX {jax.__version__} on {jax.devices()[0].platform}; EQX_ON_ERROR={equinox._errors.EQX_ON_ERROR}; "
        f"rtol {RTOL} atol {ATOL}; tc.map_batch: vmap over chunks of 128 (lax.map)"
    )

    ref_wall, ref_cpu, ref_status = scipy_rate(q_all[:k], p_all[:k])
    print(
        f"scipy reference (solve_ivp DOP853): {ref_cpu:.1f} maps per CPU second ({ref_wall:.1f} per wall second) "
        f"over the first {k} points ({ref_status.count('ok')} walked); measured again at the end"
    )
    for name, (config, options) in SOLVERS.items():
        program = jax.jit(lambda q, p, config=config: tc.map_batch(q, p, config), compiler_options=options)
        status = np.asarray(program(q_all[:k], p_all[:k])[1].status)
        same = sum(tc.status_name(int(s)) == r for s, r in zip(status, ref_status))
        print(f"{name}: status equal to scipy's on {same} of those {k} points")

    print(
        "\nmaps/s: maps per CPU second of the process (one core; best of several runs; scipy: best of 3 passes),"
        " and per wall second; compile: CPU (wall) seconds to trace and compile"
        "\n| batch | solver | maps/s | x scipy | x diffrax.Dopri8 | maps/s (wall) | walked | solver steps/map (mean / max) "
        "| compile |\n|---|---|---|---|---|---|---|---|---|"
    )
    for n in sizes:
        q, p = q_all[:n], p_all[:n]
        rates = {}
        for name, (config, options) in SOLVERS.items():
            wall, rates[name], compile_s, info = jax_rate(config, options, q, p)
            steps = np.asarray(info.solver_steps)
            walked = np.mean(np.asarray(info.status) == 0)
            print(
                f"| {n:,} | {name} | {rates[name]:,.0f} | {rates[name] / ref_cpu:.1f}x | "
                f"{rates[name] / rates[BASELINE]:.2f}x | {wall:,.0f} | {walked:.0%} | {steps.mean():.1f} / {steps.max()} "
                f"| {compile_s[1]:.1f} s ({compile_s[0]:.1f} s) |",
                flush=True,
            )
    wall, cpu, _ = scipy_rate(q_all[:k], p_all[:k])
    print(
        f"scipy reference again: {cpu:.1f} maps per CPU second ({wall:.1f} per wall second); the x scipy column used "
        f"{ref_cpu:.1f}, so with this figure multiply it by {ref_cpu / cpu:.2f}"
    )


if __name__ == "__main__":
    main()
