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
- ``fig6_timings``: the same with the impulsive pushoff at each timing (``Params.pushoff_timing``:
  ``pre``, the atlas above, ``post``, ``post_pinned``, ``simultaneous``), where the resolution
  gives those atlases a grid (``small`` and ``paper`` do);

each as PNG and PDF, and ``numbers.json``: the paper's numbers, the sample points and the
comparison of the fronts (``compare_timings``: k = 300 and k = 100 against each timing).

Resolutions (``RESOLUTIONS``): ``small`` (the default, minutes on a laptop) and ``paper``
(the paper's grid spacing of 0.001 m in r0 and 0.01 rad in trig). The impulsive walker has no
trigger, so its atlas is 1-D over the energy per step E, swept over the range of 1/2 k r0^2
of the k = 100 atlas (0 to 1.28 J). The k = 300 atlas spans r0 up to 0.08 m: above r0 =
0.06 m no stable gait was found (its energy 1/2 k r0^2 then exceeds the k = 100 walker's
largest). Every timing's atlas spans the same energies as the ``pre`` one.
"""

import json
from pathlib import Path

import numpy as np

from ..hybrid.files import write_atomically

RESOLUTIONS = {
    "small": {
        "k100": {"r0": (0.0, 0.16, 33), "trig": (-0.6, 0.3, 19)},
        "k300": {"r0": (0.0, 0.08, 17), "trig": (-0.6, 0.3, 19)},
        "impulsive": {"energy": (0.0, 1.28, 33)},
        "impulsive_post": {"energy": (0.0, 1.28, 33)},
        "impulsive_post_pinned": {"energy": (0.0, 1.28, 33)},
        "impulsive_simultaneous": {"energy": (0.0, 1.28, 33)},
        "basin_stride": 1,
        "slice_n": 31,
    },
    "paper": {
        "k100": {"r0": (0.0, 0.16, 161), "trig": (-0.6, 0.3, 91)},
        "k300": {"r0": (0.0, 0.08, 81), "trig": (-0.6, 0.3, 91)},
        "impulsive": {"energy": (0.0, 1.28, 129)},
        "impulsive_post": {"energy": (0.0, 1.28, 129)},
        "impulsive_post_pinned": {"energy": (0.0, 1.28, 129)},
        "impulsive_simultaneous": {"energy": (0.0, 1.28, 129)},
        "basin_stride": 5,
        "slice_n": 61,
    },
}
MODELS = {  # atlas name: (mode, fixed fields, pushoff timing)
    "k100": ("spring", {"k": 100.0}, "pre"),
    "k300": ("spring", {"k": 300.0}, "pre"),
    "impulsive": ("impulsive", {}, "pre"),
    "impulsive_post": ("impulsive", {}, "post"),
    "impulsive_post_pinned": ("impulsive", {}, "post_pinned"),
    "impulsive_simultaneous": ("impulsive", {}, "simultaneous"),
}
FIG6_SPEEDS = (0.6, 0.8, 0.9, 1.0, 1.05)  # [m/s]: the rows of the README's Fig. 6 table
PAPER_MODELS = ("k100", "k300", "impulsive")  # the three of the paper's Fig. 6, each atlas always made
IMPULSIVE = tuple(name for name, (mode, _, _) in MODELS.items() if mode == "impulsive")
LABELS = {
    "k100": "k = 100 N/m",
    "k300": "k = 300 N/m",
    "impulsive": "impulsive pushoff",
    "impulsive_post": "impulsive, post (front foot unilateral)",
    "impulsive_post_pinned": "impulsive, post, front foot pinned",
    "impulsive_simultaneous": "impulsive, simultaneous",
}
TIMING_LABELS = {"impulsive": "impulsive, pre"}  # the paper's impulsive curve, beside the other timings


def _save(fig, out: Path, name: str, written: list):
    import matplotlib.pyplot as plt

    for ext in ("png", "pdf"):
        fig.savefig(out / f"{name}.{ext}", dpi=150)
        written.append(out / f"{name}.{ext}")
    plt.close(fig)


def _resolution(resolution) -> tuple[dict, str]:
    """The grids of ``resolution`` (a key of ``RESOLUTIONS`` or a dict of that form) and its name."""
    if isinstance(resolution, dict):
        return resolution, "custom"
    if resolution in RESOLUTIONS:
        return RESOLUTIONS[resolution], resolution
    raise ValueError(f"resolution must be one of {sorted(RESOLUTIONS)} or a dict like them, got {resolution!r}")


def dataset_file(out: Path, name: str, search: bool = True) -> Path:
    """Where ``make_figures`` keeps the dataset ``name`` (``atlas_<name>.nc``; ``.no-search.nc``
    for an atlas by continuation alone, so that a run with the search never reuses one)."""
    return Path(out) / f"atlas_{name}{'' if search else '.no-search'}.nc"


def _load_or(name: str, path: Path, compute, log, note: str):
    """The dataset ``name`` saved at ``path``, else ``compute()``, saved there."""
    import xarray as xr

    if path.exists():
        log(f"{name}: reusing {path}")
        return xr.load_dataset(path)
    log(f"{name}: computing ({note}) -> {path}")
    ds = compute()
    write_atomically(path, ds.to_netcdf)  # a file at ``path`` is always a whole dataset
    return ds


def model_atlases(
    out,
    resolution="small",
    atlases: dict | None = None,
    workers: int = 1,
    log=print,
    names=tuple(MODELS),
    search: bool = True,
) -> tuple[dict, dict]:
    """The atlases of ``MODELS`` named in ``names`` (a timing's only where the resolution gives it a grid),
    each from ``atlases[name]`` (a path) or ``dataset_file(out, name, search)`` when there, else computed
    and saved there, as ``make_figures`` does; an atlas being computed keeps its finished chunks in
    ``out/atlas_store`` (``sweep``'s ``store``), so a run stopped part-way resumes from them.
    Returns ``({name: dataset}, {name: why})``, the second for the timings with no gait to start an
    atlas from (``post``: every E > 0 is ``flight``), searched again on the next call. ``search``: as
    ``sweep``'s (False: continuation only, much faster, may miss isolated gaits)."""
    from ..analysis.atlas import process_pool, sweep

    res, resolution = _resolution(resolution)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    given = {k: Path(v) for k, v in (atlases or {}).items()}
    # One pool for every atlas: its processes compile the attractor programs once.
    pool = process_pool(workers) if workers > 1 else None
    ds, no_gait = {}, {}
    try:
        for name in names:
            mode, fixed, timing = MODELS[name]
            if name not in PAPER_MODELS and name not in res:
                continue  # a timing the resolution gives no grid
            axes = {k: np.linspace(*v) for k, v in res[name].items()}
            try:
                ds[name] = _load_or(
                    name,
                    given.get(name, dataset_file(out, name, search)),
                    lambda: sweep(
                        axes,
                        fixed,
                        mode=mode,
                        pushoff_timing=timing,
                        workers=workers,
                        log=log,
                        executor=pool,
                        search=search,
                        store=out / "atlas_store",
                    ),
                    log,
                    f"{resolution} resolution",
                )
            except ValueError as err:  # sweep found no gait to start from
                if name in PAPER_MODELS:
                    raise
                no_gait[name] = str(err)
                log(f"{name}: {err}")
    finally:
        if pool is not None:
            pool.shutdown()
    return ds, no_gait


def make_figures(
    out, resolution: str = "small", atlases: dict | None = None, workers: int = 1, log=print, search: bool = True
) -> dict:
    """Write Figs. 3-6 and ``numbers.json`` into the folder ``out`` (created if needed).

    ``resolution``: a key of ``RESOLUTIONS``, or a dict of the same form. ``atlases``: ``{name: path}`` of saved atlases to
    use (names ``k100``, ``k300``, ``impulsive``, ``basins_k100`` and the other timings' ``impulsive_post``,
    ``impulsive_post_pinned``, ``impulsive_simultaneous``), else ``out/atlas_<name>.nc`` is used when present and
    computed and saved when not (``model_atlases``). ``workers``: processes per atlas. ``search``: as
    ``sweep``'s; False (continuation only) saves its atlases as ``atlas_<name>.no-search.nc``.
    Returns ``numbers.json``'s content."""
    from ..analysis.atlas import breakdown, point_params
    from ..analysis.basins import VARIABLES, basin_slice
    from ..analysis.pareto import cheapest_at_speed, stable_gaits
    from ..plots.atlas import plot_atlas, plot_fronts, plot_metric
    from ..plots.basins import plot_basin_slice, plot_basins
    from .samples import fig3_samples, p_star, paper_numbers, paper_points

    res, res_name = _resolution(resolution)
    out = Path(out)
    ds, no_gait = model_atlases(out, resolution, atlases, workers, log, search=search)

    def basins():
        from ..analysis.basins import atlas_basins

        return atlas_basins(ds["k100"], stride=res["basin_stride"], progress=True)

    path = Path((atlases or {}).get("basins_k100", dataset_file(out, "basins_k100", search)))
    k100 = _load_or("basins_k100", path, basins, log, f"{res_name} resolution")
    written = []
    samples = fig3_samples(k100)
    _save(plot_atlas(k100, samples), out, "fig3_k100", written)
    points = paper_points(k100)
    star = p_star(k100)
    samples_and_star = {**points, **({"p*": star} if star else {})}
    marks = {name: p[:2] for name, p in samples_and_star.items()}
    for metric in ("speed", "mcot"):
        _save(plot_metric(k100, metric, samples_and_star), out, f"fig4_{metric}", written)
    _save(plot_basins(k100, marks), out, "fig5_basins", written)
    if star is not None:
        i, j = _nearest(k100, *star[:2])
        q, period = k100["fixed_point"].values[i, j], int(k100["period"].values[i, j])
        n = res["slice_n"]
        codes, values = basin_slice(q, period, point_params(k100, (i, j)), coords=(0, 2), n=(n, n), progress=True)
        title = f"p* (r0 {star[0]:.3g} m, trig {star[1]:.3g} rad): basin slice, theta_n held at {q[1]:.4f} rad"
        _save(plot_basin_slice(codes, values, (0, 2), title=title), out, "fig5_slice_pstar", written)

    gaits = {name: stable_gaits(d) for name, d in ds.items()}
    pstar = {"p*": star[2:4]} if star else None
    _save(plot_fronts({LABELS[n]: gaits[n] for n in PAPER_MODELS}, pstar), out, "fig6_fronts", written)
    timings = compare_timings(ds, no_gait)
    if len(timings) > 1:
        _save(plot_timings(gaits, timings, pstar), out, "fig6_timings", written)
    numbers = {
        "resolution": res_name,
        "search": search,
        "grids": {name: {k: list(v) for k, v in res[name].items()} for name in MODELS if name in res},
        "paper_numbers_k100": {k: v for k, v in paper_numbers(k100).items() if k != "max_stable_r0_by_trig"},
        "points": {name: dict(zip(("r0", "trig", "speed", "mcot"), p)) for name, p in points.items()},
        "p_star": None if star is None else dict(zip(("r0", "trig", "speed", "mcot", "basin_sum"), star)),
        "stable_gaits": {name: int(len(g["speed"])) for name, g in gaits.items()},
        # What each atlas holds, by period and by failure code (as ``tcaacg atlas`` prints it).
        "breakdown": {name: breakdown(d) for name, d in ds.items()},
        # Scaled basin lengths (theta_s', theta_n, theta_n'): at the sample gaits (None off the
        # basins' sub-grid) and their median and largest over every gait with basins.
        "basins": {
            "at": {name: _basin_at(k100, *p[:2]) for name, p in samples_and_star.items()},
            "median": [_over_finite(np.median, k100[v].values) for v in VARIABLES],
            "largest": [_over_finite(np.max, k100[v].values) for v in VARIABLES],
        },
        "k300_vs_impulsive": front_summary(gaits["k300"], gaits["impulsive"]),
        "k300_vs_k100": front_summary(gaits["k300"], gaits["k100"]),
        # The README's Fig. 6 table: the least mCoT of the stable gaits at least this fast, per model.
        "cheapest_mcot_at_speed": {
            f"{v:g}": {
                n: _fraction(float(cheapest_at_speed(gaits[n]["speed"], gaits[n]["mcot"], v)[0])) for n in PAPER_MODELS
            }
            for v in FIG6_SPEEDS
        },
        "fronts_by_timing": timings,
    }
    (out / "numbers.json").write_text(json.dumps(numbers, indent=2))
    log("written: " + ", ".join(p.name for p in written) + ", numbers.json")
    return numbers


def _span(x) -> list | None:
    return [float(np.min(x)), float(np.max(x))] if np.size(x) else None


def _runs(x, mask) -> list:
    """The runs of ``x`` (sorted) where ``mask`` holds, as ``[[first, last], ...]``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], np.asarray(mask, int), [0]])))
    return [[float(x[a]), float(x[b - 1])] for a, b in zip(edges[::2], edges[1::2])]


def _fraction(x: float) -> float | None:
    return None if np.isnan(x) else float(x)


def _over_finite(reduce, x) -> float | None:
    """``reduce`` over the finite values of ``x``; None when there are none."""
    x = np.asarray(x)[np.isfinite(x)]
    return float(reduce(x)) if x.size else None


def _nearest(ds, r0: float, trig: float) -> tuple[int, int]:
    """The index of the grid point of the (r0, trig) atlas ``ds`` nearest (r0, trig)."""
    return int(np.argmin(np.abs(ds["r0"].values - r0))), int(np.argmin(np.abs(ds["trig"].values - trig)))


def _basin_at(ds, r0: float, trig: float) -> list | None:
    """The three scaled basin lengths of the atlas-with-basins ``ds`` at its grid point nearest
    (r0, trig), or None where they were not computed."""
    from ..analysis.basins import VARIABLES

    i, j = _nearest(ds, r0, trig)
    lengths = [float(ds[v].values[i, j]) for v in VARIABLES]
    return None if np.isnan(lengths).any() else lengths


def front_summary(a: dict, b: dict) -> dict:
    """``pareto.compare_fronts(a, b)`` in numbers: the common speed range, the fraction of it where
    ``a`` is cheaper and the runs of those speeds; the same for the costs where ``a`` is faster;
    and the paper's claim for ``a`` against ``b``: ``"yes"`` (cheaper at every common speed and
    faster at every common cost), ``"no"`` (at none of either) or ``"partly"``."""
    from ..analysis.pareto import compare_fronts

    versus = compare_fronts(a, b)
    cheaper, faster = versus["cheaper_fraction"], versus["faster_fraction"]
    claim = "yes" if cheaper == 1 and faster == 1 else "no" if cheaper == 0 and faster == 0 else "partly"
    return {
        "speeds": _span(versus["speeds"]),
        "cheaper_fraction": _fraction(cheaper),
        "cheaper_speeds": _runs(versus["speeds"], versus["mcot_a"] < versus["mcot_b"]),
        "costs": _span(versus["costs"]),
        "faster_fraction": _fraction(faster),
        "faster_costs": _runs(versus["costs"], versus["speed_a"] > versus["speed_b"]),
        "claim": claim if versus["speeds"].size and versus["costs"].size else "no overlap",
    }


def compare_timings(ds: dict, no_gait: dict | None = None) -> dict:
    """The paper's Fig. 6 claim at each impulsive pushoff timing: for each impulsive atlas in ``ds``
    (``{name: dataset}`` with ``k100`` and ``k300``), its timing, its stable gaits, the largest
    ``|impact loss - E| / E`` over its period-1 gaits (level ground: the energy balance), its
    speed and mCoT ranges, and ``front_summary`` of k = 300 and of k = 100 against it (``None``
    without stable gaits). ``no_gait``: ``{name: why}`` for timings whose atlas has no gait at all."""
    from ..analysis.pareto import stable_gaits

    rows = {}
    for name in IMPULSIVE:
        if name in ds:
            d = ds[name]
            g = stable_gaits(d)
            one = (d["status"].values == 0) & (d["period"].values == 1) & (d["energy"].values > 0)
            loss, energy = d["impact_loss"].values[one], d["energy"].values[one]
            row = {
                "stable_gaits": int(len(g["speed"])),
                "balance": float(np.max(np.abs(loss - energy) / energy)) if one.any() else None,
                "speed": _span(g["speed"]),
                "mcot": _span(g["mcot"]),
                "no_gait": None,
            }
            for spring in ("k300", "k100"):
                row[spring] = front_summary(stable_gaits(ds[spring]), g) if len(g["speed"]) else None
        elif name in (no_gait or {}):
            row = {"stable_gaits": 0, "balance": None, "speed": None, "mcot": None, "no_gait": no_gait[name]}
            row.update(k300=None, k100=None)
        else:
            continue
        rows[name] = {"timing": MODELS[name][2], **row}
    return rows


def plot_timings(gaits: dict, timings: dict, points: dict | None = None, path=None):
    """Fig. 6 with every impulsive timing: the stable gaits and fronts of k = 100, k = 300 and each
    timing of ``timings`` (``compare_timings``) with gaits (``gaits``: ``{name: stable_gaits}``); the
    timings without any named in the title. Returns the figure."""
    from ..plots.atlas import plot_fronts
    from ..plots.common import finish

    shown = ["k100", "k300"] + [n for n, row in timings.items() if row["stable_gaits"]]
    fig = plot_fronts({TIMING_LABELS.get(n, LABELS[n]): gaits[n] for n in shown}, points)
    missing = [MODELS[n][2] for n, row in timings.items() if not row["stable_gaits"]]
    title = "stable gaits and their Pareto fronts, impulsive pushoff at each timing"
    if missing:
        title += f"\nno stable gait: {', '.join(missing)}"
    fig.axes[0].set_title(title, fontsize=9)
    return finish(fig, path)
