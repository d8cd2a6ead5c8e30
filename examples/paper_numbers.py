"""The paper's numbers from a k = 100 atlas over (r0, trig), as the README's tables.

tcaacg atlas --k 100 --r0 0:0.16:161 --trig -0.6:0.3:91 -o atlas_k100.nc
python examples/paper_numbers.py atlas_k100.nc
"""

import sys

import numpy as np
import xarray as xr

from tcaacg_jax.analysis.atlas import stable_mask
from tcaacg_jax.model.status import PushoffClass
from tcaacg_jax.paper.samples import paper_numbers, paper_points


def intervals(x, mask) -> str:
    """The runs of ``x`` where ``mask`` holds, as 'a-b, c-d'."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return ", ".join(f"{x[a]:.3f}-{x[b - 1]:.3f}" for a, b in zip(edges[::2], edges[1::2])) or "none"


def main(path):
    ds = xr.load_dataset(path)
    n = paper_numbers(ds)
    r0, trig = ds["r0"].values, ds["trig"].values
    stable = stable_mask(ds)
    post = stable & (ds["pushoff_class"].values != PushoffClass.EXT)
    below = trig < -0.4 - 1e-9
    max_post_below = r0[post[:, below].any(axis=1)].max() if post[:, below].any() else np.nan
    by_trig = n["max_stable_r0_by_trig"]
    print(f"atlas {path}: {ds['status'].size} points, {int(stable.sum())} stable gaits")
    print("| quantity | paper | this atlas |")
    print("|---|---|---|")
    print(f"| r0 above which the spring extends in single support | 0.078 m | {n['extension_r0']:.3f} m |")
    print(
        f"| largest stable r0 at trig = {n['trig_nearest_-0.19']:.2f} | 0.1435 m | {n['max_stable_r0_at_trig_-0.19']:.3f} m |"
    )
    near = [t for t in sorted(by_trig) if -0.45 <= t <= -0.35]
    print(
        "| largest stable r0 by trig near -0.4 | jumps | "
        + ", ".join(f"{t:.2f}: {by_trig[t]:.3f}" for t in near)
        + " |"
    )
    print(f"| largest stable r0 with post-collision pushoff, trig < -0.4 | - | {max_post_below:.3f} m |")
    for t in (-0.45, -0.5):
        j = int(np.argmin(np.abs(trig - t)))
        print(f"| stable r0 intervals at trig = {trig[j]:.2f} | - | {intervals(r0, stable[:, j])} |")
    lo, hi = n["speed_range_p_ssp"]
    print(f"| speed of stable gaits in r0 > 0.1, -0.4 < trig < -0.1 | 0.8-1.2 m/s | {lo:.2f}-{hi:.2f} m/s |")
    points = paper_points(ds)
    print()
    print("| gait | r0 [m] | trig [rad] | speed [m/s] | mCoT |")
    print("|---|---|---|---|---|")
    for name, (pr0, ptrig, speed, mcot) in points.items():
        print(f"| {name} | {pr0:.3f} | {ptrig:.2f} | {speed:.3f} | {mcot:.4f} |")
    if {"p1", "p2", "p3"} <= set(points):
        p1, p2, p3 = points["p1"], points["p2"], points["p3"]
        print()
        print(f"p2 vs p3 speed: {100 * (p2[2] / p3[2] - 1):+.0f} % (paper about +32 %)")
        print(
            f"p2 vs p1 mCoT: {100 * (p2[3] / p1[3] - 1):+.0f} % (paper about -35 %); "
            f"speed: {100 * (p2[2] / p1[2] - 1):+.0f} % (paper about -10 %)"
        )


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "atlas_k100.nc")
