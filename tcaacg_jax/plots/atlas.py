"""Atlas figures: the stable period regions (paper Fig. 3), speed and cost over the atlas (Fig. 4)
and the speed-cost fronts (Fig. 6)."""

import matplotlib.pyplot as plt
import numpy as np

from ..analysis.atlas import stable_mask
from ..analysis.pareto import pareto_front
from .bifurcation import plot_boundaries
from .common import finish
from .palette import FRONT_COLOURS, METRIC_LABELS, PERIOD_COLOURS, PUSHOFF_COLOUR
from .stride import plot_forces


def plot_atlas(ds, samples=(), path=None, boundaries=()):
    """Paper Fig. 3: the period regions S_1/S_2/S_4/S_8 of an atlas dataset in the paper's
    colours (stable gaits only; white: no stable gait), the R2 (spring enabled in single
    support) and R3 (spring extending in single support) boundaries, and, for each of
    ``samples`` (``(label, x, y, Stride)``, at most four), a marker and an inset of the forces
    on the spring over that gait's stride. ``boundaries``: curves of period doublings and folds
    (``curves.bifurcation_curve`` results or their dicts) drawn over the regions, the exact
    edges of the stable regions where they exist. Returns the figure."""
    from matplotlib.colors import ListedColormap

    # The first swept coordinate (r0 in the paper) runs along x; arrays are (x, y), hence .T.
    x_name, y_name = ds["status"].dims
    x, y = ds[x_name].values, ds[y_name].values
    walking = stable_mask(ds).T
    period = np.where(walking, ds["period"].values.T, 0)
    category = np.select([period == p for p in PERIOD_COLOURS], list(range(1, 5)), 0)
    if samples:
        fig = plt.figure(figsize=(11.0, 5.2), constrained_layout=True)
        grid = fig.add_gridspec(2, 4)
        ax = fig.add_subplot(grid[:, :2])
        insets = [fig.add_subplot(grid[i // 2, 2 + i % 2]) for i in range(len(samples))]
    else:
        fig, ax = plt.subplots(figsize=(6.4, 4.8), constrained_layout=True)
        insets = []
    cmap = ListedColormap(["white"] + list(PERIOD_COLOURS.values()))
    ax.pcolormesh(x, y, category, cmap=cmap, vmin=-0.5, vmax=4.5, shading="nearest")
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
        ax.fill_between([], [], color=colour, label=f"$S_{p}$: stable period {p}")
    for (label, sx, sy, stride), inset in zip(samples, insets):
        ax.plot(sx, sy, "o", mfc="white", mec="k", ms=5)
        ax.annotate(f"({label})", (sx, sy), xytext=(4, 4), textcoords="offset points", fontsize=9)
        plot_forces(inset, stride, f"({label}) {x_name}={sx:.3g}, {y_name}={sy:.3g}")
    if insets:
        insets[0].legend(fontsize=7, loc="best")
        for inset in insets[-2:]:
            inset.set_xlabel("time since liftoff [s]", fontsize=8)
        for inset in insets[::2]:
            inset.set_ylabel("force [N]", fontsize=8)
    ax.set_xlabel(x_name)
    ax.set_ylabel(y_name)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.11), ncol=3, frameon=False)
    ax.set_title(f"stable gaits ({ds.attrs.get('mode', '')}, k = {ds.attrs.get('k', '')} N/m)", fontsize=10)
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
    ax.set_xlabel(x_name)
    ax.set_ylabel(y_name)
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
