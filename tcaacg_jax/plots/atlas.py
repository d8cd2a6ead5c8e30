"""Atlas figures: the stable period regions (paper Fig. 3), speed and cost over the atlas (Fig. 4)
and the speed-cost fronts (Fig. 6)."""

import matplotlib.pyplot as plt
import numpy as np

from ..analysis.atlas import stable_mask
from ..analysis.pareto import pareto_front
from .bifurcation import plot_boundaries
from .common import finish
from .palette import AXIS_LABELS, FRONT_COLOURS, METRIC_LABELS, PERIOD_COLOURS, PUSHOFF_COLOUR, axis_symbol
from .stride import plot_forces

# The paper's sample gaits of Fig. 3 by their definitions (``paper.samples.fig3_samples`` finds them).
SAMPLE_KINDS = {
    "a": "pushoff in SS after the trigger",
    "b": "triggered, no pushoff in SS",
    "c": "pushoff in SS at the trigger",
    "d": "not triggered in SS",
}


def plot_atlas(ds, samples=(), path=None, boundaries=()):
    """Paper Fig. 3: the period regions S_1/S_2/S_4/S_8 of an atlas dataset in the paper's
    colours (stable gaits only; white: no stable gait), the R2 (spring enabled in single
    support) and R3 (spring extending in single support) boundaries, and, for each of
    ``samples`` (``(label, x, y, Stride)``, labels of ``SAMPLE_KINDS``), a marker and an inset
    of the forces on the spring over that gait's stride. The insets fill a column (one or two
    samples) or a 2 x 2 block (three or four); the kinds of ``SAMPLE_KINDS`` without a sample
    are named under them as off the grid. ``boundaries``: curves of period doublings and folds
    (``curves.bifurcation_curve`` results or their dicts) drawn over the regions, the exact
    edges of the stable regions where they exist. On a grid of at most 12 x 12 the computed
    points are dotted (the cells are what one point decides). Returns the figure."""
    from matplotlib.colors import ListedColormap

    # The first swept coordinate (r0 in the paper) runs along x; arrays are (x, y), hence .T.
    x_name, y_name = ds["status"].dims
    x, y = ds[x_name].values, ds[y_name].values
    walking = stable_mask(ds).T
    period = np.where(walking, ds["period"].values.T, 0)
    category = np.select([period == p for p in PERIOD_COLOURS], list(range(1, 5)), 0)
    missing = [f"({label}) {text}" for label, text in SAMPLE_KINDS.items() if label not in {s[0] for s in samples}]
    if samples:
        columns = 1 if len(samples) <= 2 else 2
        fig = plt.figure(figsize=(8.6 if columns == 1 else 11.0, 5.2), constrained_layout=True)
        # two rows of insets beside the map, and under them a row for the note on missing kinds
        grid = fig.add_gridspec(
            3, 2 + columns, width_ratios=[1.0] * 2 + [0.9] * columns, height_ratios=(1, 1, 0.18 if missing else 0.01)
        )
        ax = fig.add_subplot(grid[:, :2])
        rows = 2 if len(samples) > 1 else 1
        insets = [fig.add_subplot(grid[i % 2, 2 + i // 2] if rows == 2 else grid[:2, 2]) for i in range(len(samples))]
        note = fig.add_subplot(grid[2, 2:])
        note.axis("off")
    else:
        fig, ax = plt.subplots(figsize=(6.4, 4.8), constrained_layout=True)
        insets = []
    cmap = ListedColormap(["white"] + list(PERIOD_COLOURS.values()))
    ax.pcolormesh(x, y, category, cmap=cmap, vmin=-0.5, vmax=4.5, shading="nearest")
    if len(x) * len(y) <= 144:
        gx, gy = np.meshgrid(x, y)
        ax.plot(gx.ravel(), gy.ravel(), ".", color="0.3", ms=2, label="computed point")
    klass = np.where(walking, ds["pushoff_class"].values.T, np.nan)
    if len(x) > 1 and len(y) > 1 and np.any(walking):
        for level, style, label in ((0.5, "--", "R2: enabled in SS"), (1.5, "-", "R3: extending in SS")):
            if np.nanmin(klass) < level < np.nanmax(klass):
                ax.contour(x, y, np.nan_to_num(klass, nan=-1.0), levels=[level], colors="k", linestyles=style)
                ax.plot([], [], "k" + style, label=label)
    if boundaries:
        plot_boundaries(ax, boundaries, x_name, y_name)
        ax.set_xlim(x.min(), x.max())
        ax.set_ylim(y.min(), y.max())
    for p, colour in PERIOD_COLOURS.items():
        if np.any(period == p):  # only the periods the atlas has
            ax.fill_between([], [], color=colour, label=f"$S_{p}$: stable period {p}")
    for (label, sx, sy, stride), inset in zip(samples, insets):
        ax.plot(sx, sy, "o", mfc="white", mec="k", ms=5)
        ax.annotate(f"({label})", (sx, sy), xytext=(4, 4), textcoords="offset points", fontsize=9)
        where = f"{axis_symbol(x_name)} = {sx:.3g}, {axis_symbol(y_name)} = {sy:.3g}"
        plot_forces(inset, stride, f"({label}) {SAMPLE_KINDS.get(label, '')}\n{where}")
    if insets:
        insets[0].legend(fontsize=7, loc="best")
        for inset in insets:
            inset.set_xlabel("time since liftoff [s]", fontsize=8)
            inset.set_ylabel("force [N]", fontsize=8)
        if missing:
            text = "no stable period-1 gait of these kinds on this grid: " + "; ".join(missing)
            note.text(0.0, 0.0, text, ha="left", va="bottom", fontsize=7, color="0.35", wrap=True)
    ax.set_xlabel(AXIS_LABELS.get(x_name, x_name))
    ax.set_ylabel(AXIS_LABELS.get(y_name, y_name))
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.11), ncol=3, frameon=False)
    size = " x ".join(str(n) for n in ds["status"].shape)
    ax.set_title(
        f"stable gaits ({ds.attrs.get('mode', '')}, k = {ds.attrs.get('k', '')} N/m; {size} grid)", fontsize=10
    )
    return finish(fig, path)


def plot_metric(ds, metric: str, points: dict | None = None, path=None):
    """Paper Fig. 4: ``metric`` ("speed" or "mcot") of the stable gaits of an atlas over (r0,
    trig), the region p_ssp (r0 > 0.1, -0.4 < trig < -0.1) outlined in purple, and the sample
    gaits ``points`` (``{name: (r0, trig, ...)}``) marked. Returns the figure."""
    if metric not in METRIC_LABELS:
        raise ValueError(f"metric must be one of {sorted(METRIC_LABELS)}, got {metric!r}")
    x_name, y_name = ds["status"].dims
    x, y = ds[x_name].values, ds[y_name].values
    stable = stable_mask(ds).T
    value = np.where(stable, ds[metric].values.T, np.nan)
    fig, ax = plt.subplots(figsize=(6.4, 4.8), constrained_layout=True)
    mesh = ax.pcolormesh(x, y, value, cmap="viridis", shading="nearest")
    fig.colorbar(mesh, ax=ax, label=METRIC_LABELS[metric])
    if (x_name, y_name) == ("r0", "trig"):
        ax.add_patch(
            plt.Rectangle((0.1, -0.4), x.max() - 0.1, 0.3, fill=False, ec=PUSHOFF_COLOUR, lw=2, label=r"$p_{ssp}$")
        )
        ax.legend(fontsize=8, loc="upper left")
    for name, (px, py, *_) in (points or {}).items():
        ax.plot(px, py, "o", mfc="white", mec="k", ms=5)
        ax.annotate(name, (px, py), xytext=(4, 4), textcoords="offset points", fontsize=9)
    ax.set_xlabel(AXIS_LABELS.get(x_name, x_name))
    ax.set_ylabel(AXIS_LABELS.get(y_name, y_name))
    ax.set_title(f"{metric} of stable gaits ({ds.attrs.get('mode', '')}, k = {ds.attrs.get('k', '')} N/m)", fontsize=10)
    return finish(fig, path)


def plot_fronts(models: dict, points: dict | None = None, path=None):
    """Paper Fig. 6: the (mCoT, speed) of every stable gait of each model (``{label: gaits}``,
    gaits a dict with ``speed`` and ``mcot`` arrays, as ``pareto.stable_gaits`` gives), each
    with its Pareto front (fastest at each cost, cheapest at each speed) as a staircase; ``points``
    (``{name: (speed, mcot)}``) marked. Returns the figure."""
    fig, ax = plt.subplots(figsize=(6.4, 4.8), constrained_layout=True)
    for (label, gaits), colour in zip(models.items(), FRONT_COLOURS):
        speed, mcot = np.asarray(gaits["speed"]), np.asarray(gaits["mcot"])
        ax.scatter(mcot, speed, s=3, color=colour, alpha=0.25, lw=0)
        front = pareto_front(speed, mcot)
        ax.step(
            mcot[front], speed[front], where="post", color=colour, lw=1.8, label=f"{label} ({len(speed)} stable gaits)"
        )
    for name, (px, py) in (points or {}).items():
        ax.plot(py, px, "o", mfc="white", mec="k", ms=5)
        ax.annotate(name, (py, px), xytext=(4, 4), textcoords="offset points", fontsize=9)
    ax.set_xlabel(METRIC_LABELS["mcot"])
    ax.set_ylabel(METRIC_LABELS["speed"])
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title("stable gaits and their Pareto fronts", fontsize=10)
    return finish(fig, path)
