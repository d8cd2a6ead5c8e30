"""Cost of Fig. 3's period-doubling boundaries by two-parameter continuation against the atlas.

The period-1 branch of k = 100 along r0 at trig = -0.19 doubles at r0 ~ 0.0659 and ~ 0.0826;
each doubling is continued in (r0, trig) over the whole Fig. 3 range (r0 0..0.16 m, trig
-0.6..0.3 rad) with ``tcaacg_jax.analysis.curves.bifurcation_curve``: wall time, points and
evaluations of H and DH (one forward-over-forward map Jacobian each), first with the compile
and then again with the program compiled. Against it, in the same run: ``attractors_batch``
(what the atlas runs at every grid point) on a random sample of ``--sample`` grid points of
the ``--grid`` atlas, from the default start state, compiled and then timed, scaled to the
whole grid.

    python benchmarks/bench_curves.py [--grid 161x91] [--sample 32] [--seed 0]
"""

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import tcaacg_jax as tc
from tcaacg_jax.analysis.continuation import continue_branch
from tcaacg_jax.analysis.curves import bifurcation_curve
from tcaacg_jax.analysis.search import default_start

R0, TRIG = (0.0, 0.16), (-0.6, 0.3)  # Fig. 3
LINE = {"k": 100.0, "r0": 0.05, "trig": -0.19}
Q_START = np.array([0.6965143, 0.3562584, 0.5706576])  # find_gait's fixed point at r0 = 0.05


def trace(p, events):
    """One curve per event over Fig. 3's range; returns the curves and the wall time."""
    t = time.perf_counter()
    curves = [bifurcation_curve(p, e, "r0", R0, "trig", TRIG) for e in events]
    return curves, time.perf_counter() - t


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--grid", default="161x91", help="the atlas grid, r0 x trig (default 161x91)")
    parser.add_argument("--sample", type=int, default=32, help="atlas points timed (default 32)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    n_r0, n_trig = (int(n) for n in args.grid.split("x"))

    p = tc.Params(**LINE)
    t = time.perf_counter()
    line = continue_branch(p, "r0", 0.09, q0=Q_START, switch=False)
    t_line = time.perf_counter() - t
    events = [e for e in line.events if e.type == "period_doubling"]
    print(
        f"1-parameter branch r0 0.05..0.09 at trig -0.19: {len(line.branches[0].points)} points, "
        f"period doublings at r0 = {', '.join(f'{e.value:.6f}' for e in events)} ({t_line:.1f} s, compile included)"
    )

    _, t_cold = trace(p, events)
    curves, t_warm = trace(p, events)

    rng = np.random.default_rng(args.seed)
    r0 = np.linspace(*R0, n_r0)[rng.integers(0, n_r0, args.sample)]
    trig = np.linspace(*TRIG, n_trig)[rng.integers(0, n_trig, args.sample)]
    batch = tc.Params(k=np.full(args.sample, LINE["k"]), r0=r0, trig=trig)
    qs = jnp.asarray(np.array([default_start(batch[i]) for i in range(args.sample)]))
    t = time.perf_counter()
    jax.block_until_ready(tc.attractors_batch(qs, batch))
    t_atlas_cold = time.perf_counter() - t
    t = time.perf_counter()
    found = jax.block_until_ready(tc.attractors_batch(qs, batch))
    t_atlas = time.perf_counter() - t
    per_point = t_atlas / args.sample
    full = per_point * n_r0 * n_trig

    print()
    print(f"{'':34s} {'points':>7s} {'evals':>7s} {'wall [s]':>9s} {'ms/point':>9s} {'ms/eval':>8s}  ends")
    for c in curves:
        v = c.values()
        ends = ", ".join(
            f"{c.ends[d]['reason']} at ({c.ends[d]['values'][0]:.4f}, {c.ends[d]['values'][1]:.3f})"
            for d in ("backward", "forward")
        )
        name = f"PD curve from r0 = {c.points[c.start].values[0]:.4f}"
        print(
            f"{name:34s} {len(c.points):7d} {c.evaluations:7d} {c.seconds:9.2f} "
            f"{1e3 * c.seconds / len(c.points):9.1f} {1e3 * c.seconds / c.evaluations:8.2f}  {ends}"
        )
        print(
            f"{'':34s} r0 {v[:, 0].min():.4f}..{v[:, 0].max():.4f}, trig {v[:, 1].min():.3f}..{v[:, 1].max():.3f}; "
            f"{len(c.class_switches)} pushoff-class switches passed"
        )
    n_points = sum(len(c.points) for c in curves)
    n_evals = sum(c.evaluations for c in curves)
    print(
        f"{'both PD curves (compiled)':34s} {n_points:7d} {n_evals:7d} {t_warm:9.2f} "
        f"{1e3 * t_warm / n_points:9.1f} {1e3 * t_warm / n_evals:8.2f}"
    )
    print(f"{'both PD curves, compile included':34s} {'':7s} {'':7s} {t_cold:9.2f}")
    print(
        f"{f'attractors_batch, {args.sample} points':34s} {args.sample:7d} {'':7s} {t_atlas:9.2f} "
        f"{1e3 * per_point:9.1f}  (first call {t_atlas_cold:.1f} s; "
        f"{int(np.sum(np.asarray(found.status) == 0))} walk)"
    )
    print(f"{f'atlas {n_r0} x {n_trig}, scaled':34s} {n_r0 * n_trig:7d} {'':7s} {full:9.0f} {1e3 * per_point:9.1f}")
    print()
    print(
        f"The PD boundaries cost {t_warm:.1f} s ({t_cold:.0f} s with the compile) against {full:.0f} s for the "
        f"atlas on one process: {full / t_warm:.0f}x less (compiled)."
    )


if __name__ == "__main__":
    main()
