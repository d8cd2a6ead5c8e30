"""Basin throughput (paper Fig. 5): perturbation walks per second of ``basins.basins_batch`` at
several block sizes on a sample of an atlas's stable gaits, and the wall time of Fig. 5
(``atlas_basins`` + ``plot_basins``) at the default resolution, on one process.

    python benchmarks/bench_basins.py [--atlas FILE.nc] [--points 8] [--blocks 32,64,128]
                                      [--stride 5] [--n 25] [--fig docs/fig5_basins.png]

Without ``--atlas`` the small default atlas is computed first (``tcaacg atlas``, not timed).
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--atlas", default=None, help="atlas file (default: compute the small default atlas)")
    ap.add_argument("--points", type=int, default=8, help="stable gaits in the throughput sample")
    ap.add_argument("--blocks", default="32,64,128")
    ap.add_argument("--stride", type=int, default=5)
    ap.add_argument("--n", type=int, default=25)
    ap.add_argument("--fig", default=None, help="where to save Fig. 5 (default: a temporary file)")
    args = ap.parse_args()

    import xarray as xr

    print(f"machine: {os.cpu_count()} cores")
    if args.atlas is None:
        args.atlas = str(ROOT / "benchmarks" / "bench_basins_atlas.nc")
        subprocess.run([sys.executable, "-m", "tcaacg_jax.cli", "atlas", "-o", args.atlas], check=True)
    ds = xr.load_dataset(args.atlas)

    import tcaacg_jax as tc
    from tcaacg_jax.analysis.atlas import FIELDS, stable_mask
    from tcaacg_jax.analysis.basins import atlas_basins, basins_batch
    from tcaacg_jax.paper.samples import paper_points
    from tcaacg_jax.plots.basins import plot_basins

    stable = np.argwhere(stable_mask(ds))
    print(f"atlas {args.atlas}: {ds['status'].shape}, {len(stable)} stable gaits")
    pick = stable[np.random.default_rng(0).choice(len(stable), min(args.points, len(stable)), replace=False)]
    index = tuple(pick.T)
    fields = {f: np.full(len(pick), float(ds.attrs[f])) for f in FIELDS if f in ds.attrs}
    for axis, d in enumerate(ds["status"].dims):
        fields[d] = ds[d].values[pick[:, axis]]
    params = tc.Params(mode=ds.attrs.get("mode", "spring"), **fields)
    qs, periods = ds["fixed_point"].values[index], ds["period"].values[index]
    walks = len(pick) * 3 * args.n
    print(f"\nthroughput: {len(pick)} gaits x 3 x {args.n} perturbations = {walks} walks")
    print(f"{'block':>6} {'first call [s]':>15} {'walks/s':>9} {'map steps/s':>12} {'steps/walk':>11}")
    for block in (int(b) for b in args.blocks.split(",")):
        t = time.perf_counter()
        basins_batch(qs, periods, params, n=args.n, block=block)
        first = time.perf_counter() - t
        t = time.perf_counter()
        basin = basins_batch(qs, periods, params, n=args.n, block=block)
        seconds = time.perf_counter() - t
        steps = basin.steps.sum()
        print(f"{block:6d} {first:15.1f} {walks / seconds:9.1f} {steps / seconds:12.0f} {steps / walks:11.2f}")

    path = args.fig or os.path.join(tempfile.mkdtemp(prefix="bench_basins_"), "fig5_basins.png")
    points = {k: v[:2] for k, v in paper_points(ds).items()} if ds["status"].dims == ("r0", "trig") else None
    t = time.perf_counter()
    out = atlas_basins(ds, stride=args.stride, n=args.n, progress=True)
    basins_time = time.perf_counter() - t
    plot_basins(out, points=points, path=path)
    total = time.perf_counter() - t
    computed = int(np.isfinite(out["basin_dtheta_s"].values).sum())
    print(
        f"\nFig. 5 (stride {args.stride}, n = {args.n}): {computed} gaits x {3 * args.n} walks; "
        f"atlas_basins {basins_time:.0f} s, with plot {total:.0f} s wall ({computed * 3 * args.n / basins_time:.0f} walks/s) -> {path}"
    )
    for name in ("basin_dtheta_s", "basin_theta_n", "basin_dtheta_n"):
        v = out[name].values[np.isfinite(out[name].values)]
        if v.size:
            print(f"  {name:15s} scaled: median {np.median(v):.3f}, max {v.max():.3f}")


if __name__ == "__main__":
    main()
