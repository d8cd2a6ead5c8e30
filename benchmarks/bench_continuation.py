"""Continuation throughput: branch points per second along the TC-AACG's r0 line (theta_trig
-0.19, k 100: period doublings, a period-2 bubble, pushoff-class switches) and along the
simplest walker's slope (its cascade), against the atlas's cost per grid point measured in the
same run on the same line (``atlas`` over a 1-D grid of r0 from the same seed).

    .venv/bin/python benchmarks/bench_continuation.py [--points 25] [--one-core]

What it reports per case: wall time of the first call (compilation included) and of a second,
warm call; branch points, located events, corrector calls and points/s. The atlas row is the
same r0 line as a 1-D atlas of ``--points`` grid points (continuation from the seed, walks where
needed), so the two cost figures come from one run. Limits: each corrector call is a few Newton
iterations of the period-P map with a 4-column forward-mode Jacobian, run for one branch at a
time (no batching over branches), and event location takes 10-40 corrector calls per event.
"""

import argparse
import os
import sys
import time


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=25, help="grid points of the atlas row (default 25)")
    parser.add_argument("--one-core", action="store_true", help="pin this process to one core")
    args = parser.parse_args()
    if args.one_core:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from pinning import pin_to_one_core

        print(pin_to_one_core())

    import numpy as np

    import tcaacg_jax as tc
    from tcaacg_jax.analysis import continuation
    from tcaacg_jax.analysis.atlas import atlas

    calls = {"n": 0}
    correct = continuation._Tracer.correct

    def counting(self, *a):
        calls["n"] += 1
        return correct(self, *a)

    continuation._Tracer.correct = counting

    cases = {
        "TC-AACG, r0 0.02-0.14 (trig -0.19, k 100)": (tc.Params(k=100.0, r0=0.02, trig=-0.19), "r0", 0.14),
        "simplest walker, slope 0.009-0.0185": (
            tc.Params(mode="passive", b=1.0, l=1.0, g=1.0, slope=0.009),
            "slope",
            0.0185,
        ),
    }
    print(f"cores: {sorted(os.sched_getaffinity(0))}")
    print("| case | first call [s] | warm call [s] | branches | points | events | corrector calls | points/s (warm) |")
    print("|---|---|---|---|---|---|---|---|")
    seeds = {}
    for name, (p, field, stop) in cases.items():
        gait = tc.find_gait(p)
        seeds[name] = gait
        times = []
        for _ in range(2):
            calls["n"] = 0
            t0 = time.perf_counter()
            out = continuation.continue_branch(p, field, stop, q0=np.asarray(gait.fixed_point), period=gait.period)
            times.append(time.perf_counter() - t0)
        points = sum(len(b.points) for b in out.branches)
        print(
            f"| {name} | {times[0]:.1f} | {times[1]:.1f} | {len(out.branches)} | {points} | {len(out.events)} "
            f"| {calls['n']} | {points / times[1]:.1f} |"
        )
        sys.stdout.flush()

    name = next(iter(cases))
    p, field, stop = cases[name]
    axes = {"r0": np.linspace(0.02, 0.14, args.points)}
    gait = seeds[name]
    times = []
    for _ in range(2):
        t0 = time.perf_counter()
        out = atlas(p, axes, {(0,): (np.asarray(gait.fixed_point), gait.period)}, chunk_size=32)
        times.append(time.perf_counter() - t0)
    ok = int(np.sum(out["status"] == tc.Status.OK))
    print(
        f"| atlas row, {args.points} grid points of r0 0.02-0.14 | {times[0]:.1f} | {times[1]:.1f} | - | {ok} walk "
        f"| - | - | {args.points / times[1]:.1f} |"
    )


if __name__ == "__main__":
    main()
