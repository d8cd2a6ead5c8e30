"""Every figure of the paper (Figs. 3-6) and the numbers it quotes, from one call.

``make_figures(out)`` computes what ``out`` does not hold yet, and reuses what it does: the
atlases of the spring walker at k = 100 and k = 300 N/m and of the impulsive pushoff, and the
basins of the k = 100 atlas (netCDF files in ``out``, or given). Then it writes

- ``fig3_k100``: period regions with force insets (a)-(d);
- ``fig4_speed``, ``fig4_mcot``: speed and mCoT over (r0, trig) with p1, p2, p3 (and p*);
- ``fig5_basins``: the scaled basin lengths with p1, p2, p3, p*; ``fig5_slice_pstar``: the
  basin of p* in (theta_s', theta_n');
- ``fig6_fronts``: the (mCoT, speed) of every stable gait of the three models and their
  Pareto fronts;

each as PNG and PDF, and ``numbers.json``: the paper's numbers, the sample points and the
comparison of the fronts.

Resolutions (``RESOLUTIONS``): ``small`` (the default, minutes on a laptop) and ``paper``
(the paper's grid spacing of 0.001 m in r0 and 0.01 rad in trig). The impulsive walker has no
trigger, so its atlas is 1-D over the energy per step E, swept over the range of 1/2 k r0^2
of the k = 100 atlas (0 to 1.28 J). The k = 300 atlas spans r0 up to 0.08 m: above r0 =
0.06 m no stable gait was found (its energy 1/2 k r0^2 then exceeds the k = 100 walker's
largest).
"""

import json
from pathlib import Path

import numpy as np

RESOLUTIONS = {
    "small": {
        "k100": {"r0": (0.0, 0.16, 33), "trig": (-0.6, 0.3, 19)},
        "k300": {"r0": (0.0, 0.08, 17), "trig": (-0.6, 0.3, 19)},
        "impulsive": {"energy": (0.0, 1.28, 33)},
        "basin_stride": 1,
        "slice_n": 31,
    },
    "paper": {
        "k100": {"r0": (0.0, 0.16, 161), "trig": (-0.6, 0.3, 91)},
        "k300": {"r0": (0.0, 0.08, 81), "trig": (-0.6, 0.3, 91)},
        "impulsive": {"energy": (0.0, 1.28, 129)},
        "basin_stride": 5,
        "slice_n": 61,
    },
}
MODELS = {  # atlas name: (mode, fixed fields)
    "k100": ("spring", {"k": 100.0}),
    "k300": ("spring", {"k": 300.0}),
    "impulsive": ("impulsive", {}),
}
LABELS = {"k100": "k = 100 N/m", "k300": "k = 300 N/m", "impulsive": "impulsive pushoff"}


def _save(fig, out: Path, name: str, written: list):
    import matplotlib.pyplot as plt

    for ext in ("png", "pdf"):
        fig.savefig(out / f"{name}.{ext}", dpi=150)
        written.append(out / f"{name}.{ext}")
    plt.close(fig)


def make_figures(out, resolution: str = "small", atlases: dict | None = None, workers: int = 1, log=print) -> dict:
    """Write Figs. 3-6 and ``numbers.json`` into the folder ``out`` (created if needed).

    ``resolution``: a key of ``RESOLUTIONS``, or a dict of the same form. ``atlases``: ``{name: path}`` of saved atlases to
    use (names ``k100``, ``k300``, ``impulsive``, ``basins_k100``), else ``out/atlas_<name>.nc``
    is used when present and computed and saved when not. ``workers``: processes per atlas.
    Returns ``numbers.json``'s content."""
    import xarray as xr

    from ..analysis.atlas import point_params, process_pool, sweep
    from ..analysis.basins import basin_slice
    from ..analysis.pareto import compare_fronts, stable_gaits
    from ..plots.atlas import plot_atlas, plot_fronts, plot_metric
    from ..plots.basins import plot_basin_slice, plot_basins
    from .samples import fig3_samples, p_star, paper_numbers, paper_points

    if isinstance(resolution, dict):
        res, resolution = resolution, "custom"
    elif resolution in RESOLUTIONS:
        res = RESOLUTIONS[resolution]
    else:
        raise ValueError(f"resolution must be one of {sorted(RESOLUTIONS)} or a dict like them, got {resolution!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    given = {k: Path(v) for k, v in (atlases or {}).items()}

    def load_or(name, compute):
        path = given.get(name, out / f"atlas_{name}.nc")
        if path.exists():
            log(f"{name}: reusing {path}")
            return xr.load_dataset(path)
        log(f"{name}: computing ({resolution} resolution) -> {path}")
        ds = compute()
        ds.to_netcdf(path)
        return ds

    # One pool for every atlas: its processes compile the attractor programs once.
    pool = process_pool(workers) if workers > 1 else None
    ds = {}
    try:
        for name, (mode, fixed) in MODELS.items():
            axes = {k: np.linspace(*v) for k, v in res[name].items()}
            ds[name] = load_or(name, lambda: sweep(axes, fixed, mode=mode, workers=workers, log=log, executor=pool))
    finally:
        if pool is not None:
            pool.shutdown()

    def basins():
        from ..analysis.basins import atlas_basins

        return atlas_basins(ds["k100"], stride=res["basin_stride"], progress=True)

    k100 = load_or("basins_k100", basins)
    written = []
    samples = fig3_samples(k100)
    _save(plot_atlas(k100, samples), out, "fig3_k100", written)
    points = paper_points(k100)
    star = p_star(k100)
    marks = {name: p[:2] for name, p in points.items()}
    if star is not None:
        marks["p*"] = star[:2]
    for metric in ("speed", "mcot"):
        _save(plot_metric(k100, metric, {**points, **({"p*": star} if star else {})}), out, f"fig4_{metric}", written)
    _save(plot_basins(k100, marks), out, "fig5_basins", written)
    if star is not None:
        i, j = (
            int(np.argmin(np.abs(k100["r0"].values - star[0]))),
            int(np.argmin(np.abs(k100["trig"].values - star[1]))),
        )
        q, period = k100["fixed_point"].values[i, j], int(k100["period"].values[i, j])
        n = res["slice_n"]
        codes, values = basin_slice(q, period, point_params(k100, (i, j)), coords=(0, 2), n=(n, n))
        title = f"p* (r0 {star[0]:.3g} m, trig {star[1]:.3g} rad): basin slice, theta_n held at {q[1]:.4f} rad"
        _save(plot_basin_slice(codes, values, (0, 2), title=title), out, "fig5_slice_pstar", written)

    gaits = {name: stable_gaits(d) for name, d in ds.items()}
    _save(
        plot_fronts({LABELS[n]: g for n, g in gaits.items()}, {"p*": star[2:4]} if star else None),
        out,
        "fig6_fronts",
        written,
    )
    versus = compare_fronts(gaits["k300"], gaits["impulsive"])
    numbers = {
        "resolution": resolution,
        "grids": {name: {k: list(v) for k, v in res[name].items()} for name in MODELS},
        "paper_numbers_k100": {k: v for k, v in paper_numbers(k100).items() if k != "max_stable_r0_by_trig"},
        "points": {name: dict(zip(("r0", "trig", "speed", "mcot"), p)) for name, p in points.items()},
        "p_star": None if star is None else dict(zip(("r0", "trig", "speed", "mcot", "basin_sum"), star)),
        "stable_gaits": {name: int(len(g["speed"])) for name, g in gaits.items()},
        "k300_vs_impulsive": {
            "speeds": [float(versus["speeds"].min()), float(versus["speeds"].max())] if versus["speeds"].size else None,
            "cheaper_fraction": versus["cheaper_fraction"],
            "costs": [float(versus["costs"].min()), float(versus["costs"].max())] if versus["costs"].size else None,
            "faster_fraction": versus["faster_fraction"],
        },
    }
    (out / "numbers.json").write_text(json.dumps(numbers, indent=2))
    log("written: " + ", ".join(p.name for p in written) + ", numbers.json")
    return numbers
