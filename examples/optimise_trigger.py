"""Design of the pushoff timing by gradient-based optimisation (issue 5): is triggering near
the midpoint between the apex (trig = 0) and the collision best for speed and cost, as the
paper concludes?

1. At r0 = 0.11 m (k = 100 N/m), over trig alone from a poor start (trig = -0.15 rad, the
   early-trigger end of the walking range; at trig = 0.1 there is no gait: flight): the
   fastest gait, the fastest with mCoT <= 0.068, the cheapest, and the cheapest with
   V >= 1 m/s. For the fastest and the cheapest, the trigger angle -trig is compared with the
   stance angle at collision theta_s^-: the midpoint is -trig = theta_s^- / 2.
2. Trade-off fronts over (trig, r0): the fastest gait for each of several mCoT caps, and the
   cheapest for each of several least speeds, each from three starts (p2, and two gaits on
   the paper's ridge of stable walking at trig = -0.19 rad, r0 = 0.12 and 0.14 m); the best
   per bound.
3. With ``--atlas FILE`` (a full grid from ``tcaacg atlas --k 100 --r0 0:0.16:161
   --trig=-0.6:0.3:91``): the fronts read from the grid (the best stable period-1 grid point
   with lambda_max <= 1 - margin) against the optimiser's, and the evaluation counts. The
   best per bound is also placed between apex and collision (-trig / theta_s^-).

About 5 min on 2 CPU cores, 1.5 min of it compiling.

All problems of one objective are one ``optimise`` call (one batched evaluation per step);
both calls have 23 problems, so they share one compiled program. Problems of part 1 fix r0
by the bounds r0 in [0.11, 0.11].

    python examples/optimise_trigger.py [--atlas atlas_k100.nc] [--plot front.png]
"""

import argparse
import time

import numpy as np

import tcaacg_jax as tc
from tcaacg_jax.analysis.optimisation import OPT_STATUS_NAMES, OptimiseSettings, OptStatus, optimise

MARGIN = 0.05
R0 = 0.11
POOR = (-0.15, R0)  # (trig [rad], r0 [m])
# p2, and two gaits on the paper's ridge of stable walking at trig = -0.19 rad (up to r0 = 0.1435 m).
STARTS = {"p2": (-0.25, R0), "ridge": (-0.19, 0.12), "top": (-0.19, 0.14)}
CAPS = [0.06, 0.065, 0.07, 0.075, 0.08, 0.09, 0.10]  # mCoT caps of the speed front
SPEEDS = [0.9, 0.95, 1.0, 1.05, 1.1, 1.15, 1.2]  # least speeds [m/s] of the cost front
USABLE = (OptStatus.CONVERGED, OptStatus.LEFT_WALKING_REGION, OptStatus.NOT_SMOOTH, OptStatus.MAX_EVALS)


def start_gait(trig, r0):
    """The stable period-1 fixed point at (trig, r0), found as ``tcaacg walk`` does."""
    gait = tc.find_gait(tc.Params(r0=r0, trig=trig))
    if gait.status != "ok" or gait.period != 1:
        raise SystemExit(f"no stable period-1 gait at trig={trig}, r0={r0}: {gait.search}")
    return np.array(gait.fixed_point)


def problems(part1, front, guesses):
    """One batch: ``part1`` bounds at r0 = 0.11 from the poor start, then each ``front``
    bound from each start. Returns (start Params, q guesses, bounds, r0 bounds, rows), a row
    (start name, bound, r0 bounds) per problem."""
    rows = [("poor", b, (R0, R0)) for b in part1]
    rows += [(name, b, (0.0, 0.16)) for b in front for name in STARTS]
    where = {"poor": POOR, **STARTS}
    trig = np.array([where[n][0] for n, _, _ in rows])
    r0 = np.array([where[n][1] for n, _, _ in rows])
    lo, hi = np.array([r[2] for r in rows]).T
    return (
        tc.Params(trig=trig, r0=r0),
        np.stack([guesses[n] for n, _, _ in rows]),
        np.array([b for _, b, _ in rows]),
        (lo, hi),
        rows,
    )


def collision_angle(params, q):
    """theta_s at heel strike [rad] (the stance leg's angle at collision)."""
    s = tc.stride(q, params)
    return float(np.interp(s.strike_time, s.t, s.theta_s))


def run(objective, part1, front, guesses):
    start, q0, bound, (lo, hi), rows = problems(part1, front, guesses)
    t = time.perf_counter()
    res = optimise(start, q0, objective, bound, ("trig", "r0"), margin=MARGIN, bounds={"r0": (lo, hi)})
    print(
        f"\n{objective}: {len(rows)} problems in {time.perf_counter() - t:.0f} s (compile included), "
        f"{int(res.evaluations.sum())} map-gradient evaluations in all"
    )
    return res, rows


def describe(res, i):
    m = res.metrics
    return (
        f"{OPT_STATUS_NAMES[res.status[i]]:20s} trig {res.theta[i, 0]:+.4f} r0 {res.theta[i, 1]:.4f}  "
        f"V {m.speed[i]:.4f} mCoT {m.mcot[i]:.5f} lam {m.max_abs_eig[i]:.3f}  evals {res.evaluations[i]}"
    )


def best_per_bound(res, rows, objective):
    """For each front bound, the better usable, feasible optimum of the starts: {bound: i}."""
    out = {}
    for i, (name, b, _) in enumerate(rows):
        if name == "poor" or res.status[i] not in USABLE or np.max(res.constraints[i]) > OptimiseSettings().feas_tol:
            continue
        value = res.metrics.speed[i] if objective == "speed" else -res.metrics.mcot[i]
        j = out.get(b)
        if j is None or value > (res.metrics.speed[j] if objective == "speed" else -res.metrics.mcot[j]):
            out[b] = i
    return out


def atlas_fronts(path):
    """The fronts read from a grid atlas: stable period-1 points with lambda_max <= 1 - margin."""
    import xarray as xr

    ds = xr.load_dataset(path)
    ok = (ds.status == 0) & (ds.period == 1) & (ds.max_abs_eig <= 1 - MARGIN)
    speed, mcot = ds.speed.values[ok.values], ds.mcot.values[ok.values]
    r0, trig = np.meshgrid(ds.r0.values, ds.trig.values, indexing="ij")
    r0, trig = r0[ok.values], trig[ok.values]

    def pick(mask, key):
        if not mask.any():
            return None
        i = np.flatnonzero(mask)[np.argmax(key[mask])]
        return trig[i], r0[i], speed[i], mcot[i]

    fastest = {c: pick(mcot <= c, speed) for c in CAPS}
    cheapest = {v: pick(speed >= v, -mcot) for v in SPEEDS}
    return fastest, cheapest, int(ds.status.size), (speed, mcot)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--atlas", default=None, help="netCDF grid atlas of k = 100 N/m to compare against")
    ap.add_argument("--plot", default=None, metavar="FILE.png", help="speed/mCoT plot of the fronts")
    args = ap.parse_args()

    guesses = {name: start_gait(*where) for name, where in {"poor": POOR, **STARTS}.items()}
    fast, fast_rows = run("speed", [np.inf, 0.068], CAPS, guesses)
    cheap, cheap_rows = run("mcot", [0.0, 1.0], SPEEDS, guesses)

    print(f"\n1. r0 = {R0} m, over trig from trig = {POOR[0]}:")
    for res, i, what in (
        (fast, 0, "fastest"),
        (fast, 1, "fastest, mCoT <= 0.068"),
        (cheap, 0, "cheapest"),
        (cheap, 1, "cheapest, V >= 1"),
    ):
        print(f"  {what:24s} {describe(res, i)}")
    for res, what in ((fast, "fastest"), (cheap, "cheapest")):
        trig = float(res.theta[0, 0])
        collision = collision_angle(tc.Params(r0=R0, trig=trig), res.metrics.q[0])
        print(
            f"  {what}: trigger at theta_s = {-trig:.4f} rad, collision at theta_s^- = {collision:.4f} rad: "
            f"-trig / theta_s^- = {-trig / collision:.3f} (midpoint: 0.5)"
        )

    fronts = {
        "speed": (fast, fast_rows, best_per_bound(fast, fast_rows, "speed")),
        "mcot": (cheap, cheap_rows, best_per_bound(cheap, cheap_rows, "mcot")),
    }
    print("\n2. fronts over (trig, r0), each problem:")
    for objective, (res, rows, _) in fronts.items():
        for i, (name, b, _) in enumerate(rows):
            if name != "poor":
                print(
                    f"  {objective} {'mCoT <=' if objective == 'speed' else 'V >='} {b:<6g} from {name:5s}: {describe(res, i)}"
                )
    print("  best per bound, with the trigger's place between apex and collision (-trig / theta_s^-):")
    for objective, (res, rows, best) in fronts.items():
        for b, i in best.items():
            ratio = -res.theta[i, 0] / collision_angle(
                tc.Params(trig=float(res.theta[i, 0]), r0=float(res.theta[i, 1])), res.metrics.q[i]
            )
            print(
                f"  {objective} {'mCoT <=' if objective == 'speed' else 'V >='} {b:<6g}: {describe(res, i)}  ratio {ratio:.3f}"
            )

    if args.atlas:
        fastest, cheapest, points, cloud = atlas_fronts(args.atlas)
        print(
            f"\n3. atlas {args.atlas}: {points} grid points; optimiser: "
            f"{int(fast.evaluations.sum())} + {int(cheap.evaluations.sum())} map-gradient evaluations"
        )
        for label, grid, (res, rows, best), key in (
            ("mCoT <=", fastest, fronts["speed"], "speed"),
            ("V >=", cheapest, fronts["mcot"], "mcot"),
        ):
            for b in grid:
                g = grid[b]
                atlas = "none" if g is None else f"trig {g[0]:+.2f} r0 {g[1]:.3f} V {g[2]:.4f} mCoT {g[3]:.5f}"
                mine = (
                    "none"
                    if b not in best
                    else f"trig {res.theta[best[b], 0]:+.4f} r0 {res.theta[best[b], 1]:.4f} "
                    f"V {res.metrics.speed[best[b]]:.4f} mCoT {res.metrics.mcot[best[b]]:.5f}"
                )
                print(f"  {label} {b:<6g} atlas: {atlas:46s} optimiser: {mine}")

    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4.5))
        if args.atlas:
            ax.scatter(cloud[1], cloud[0], s=2, c="0.8", label=f"atlas: stable period-1, lambda <= {1 - MARGIN:g}")
            ax.step(
                [c for c in CAPS if fastest[c]],
                [fastest[c][2] for c in CAPS if fastest[c]],
                where="post",
                c="0.4",
                label="atlas front",
            )
        for (objective, (res, _, best)), marker in zip(fronts.items(), "os"):
            idx = list(best.values())
            ax.plot(
                res.metrics.mcot[idx],
                res.metrics.speed[idx],
                marker,
                mfc="none",
                label=f"optimiser, objective {objective}",
            )
        ax.set_xlabel("mCoT")
        ax.set_ylabel("speed [m/s]")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=150)
        print(f"plot: {args.plot}")


if __name__ == "__main__":
    main()
