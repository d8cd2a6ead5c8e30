"""Basin figures: the paper's Fig. 5 over an atlas, and 2-D
basin slices of one gait (``basins.py`` computes both)."""

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.patches import Patch

from ..analysis.atlas import stable_mask
from ..analysis.basins import NOT_BACK, RETURNED, SCALE, VARIABLES
from ..model.status import STATUS_NAMES
from .common import finish

COORD_LABELS = (r"$\dot\theta_s$ [rad/s]", r"$\theta_n$ [rad]", r"$\dot\theta_n$ [rad/s]")
COORD_SYMBOLS = (r"$\dot\theta_s$", r"$\theta_n$", r"$\dot\theta_n$")


def _point_xy(ds, where):
    """A sample point as (x, y) values of the atlas's two swept coordinates: given as values,
    or as a grid index (two ints)."""
    x_name, y_name = ds["status"].dims
    px, py = where[:2]
    if all(isinstance(v, (int, np.integer)) for v in (px, py)):
        return float(ds[x_name].values[px]), float(ds[y_name].values[py])
    return float(px), float(py)


def plot_basins(ds, points: dict | None = None, path=None):
    """Paper Fig. 5: the scaled basin lengths (``basins.atlas_basins``) along theta_s',
    theta_n, theta_n', one panel each, over the atlas's two swept coordinates (the first on x,
    as in ``plots.atlas.plot_atlas``), on the computed sub-grid, on one colour scale; the
    boundary of the stable region of the full atlas in black (white inside it: not computed
    or, outside, no stable gait). ``points``: ``{name: (x, y)}`` in coordinate values, or
    ``{name: (i, j)}`` grid indices (ints), marked on every panel. Returns the figure."""
    x_name, y_name = ds["status"].dims
    missing = [v for v in VARIABLES if v not in ds]
    if missing:
        raise ValueError(f"ds has no basin variables {missing}: run basins.atlas_basins first")
    sx, sy = ds[VARIABLES[0]].attrs.get("stride", (1, 1))
    sub = ds.isel({x_name: slice(None, None, int(sx)), y_name: slice(None, None, int(sy))})
    x, y = sub[x_name].values, sub[y_name].values
    values = [sub[v].values.T for v in VARIABLES]
    finite = np.concatenate([v[np.isfinite(v)] for v in values])
    vmax = float(finite.max()) if finite.size else 1.0
    stable = stable_mask(ds).T.astype(float)
    fig, axes = plt.subplots(1, 3, figsize=(15.0, 4.6), sharey=True, constrained_layout=True)
    for c, (ax, value) in enumerate(zip(axes, values)):
        mesh = ax.pcolormesh(x, y, value, cmap="viridis", vmin=0.0, vmax=vmax, shading="nearest")
        if stable.shape[0] > 1 and stable.shape[1] > 1 and 0 < stable.mean() < 1:
            ax.contour(ds[x_name].values, ds[y_name].values, stable, levels=[0.5], colors="k", linewidths=0.6)
        for name, where in (points or {}).items():
            px, py = _point_xy(ds, where)
            ax.plot(px, py, "o", mfc="white", mec="k", ms=5)
            ax.annotate(name, (px, py), xytext=(4, 4), textcoords="offset points", fontsize=9)
        ax.set_xlabel(x_name)
        ax.set_title(f"basin along {COORD_SYMBOLS[c]} (length x {SCALE[c]:g})", fontsize=10)
    axes[0].set_ylabel(y_name)
    fig.colorbar(mesh, ax=axes, label="scaled basin length", shrink=0.9)
    a = ds[VARIABLES[0]].attrs
    fig.suptitle(
        f"basins of attraction of stable gaits ({ds.attrs.get('mode', '')}, k = {ds.attrs.get('k', '')} N/m; "
        f"n = {a.get('n', '')} perturbations per coordinate, every {sx} x {sy} grid point)",
        fontsize=10,
    )
    return finish(fig, path)


def plot_basin_slice(codes, axes_values, coords, path=None, title: str = ""):
    """A 2-D basin slice (``basins.basin_slice``): colour = outcome of the walk from each
    start (returned to the gait, not back after n_steps, or the failing step's status), over
    the absolute values ``axes_values = (x, y)`` of coordinates ``coords = (i, j)``; the gait
    (the middle of both grids) marked with a star. Returns the figure."""
    codes = np.asarray(codes)
    x, y = (np.asarray(v) for v in axes_values)
    present = sorted(int(c) for c in np.unique(codes))
    names = {RETURNED: "returned", NOT_BACK: "not back"}
    names.update({c: STATUS_NAMES[c] for c in present if c > 0})
    fixed = {RETURNED: "teal", NOT_BACK: "0.6"}
    failure_colours = iter(plt.get_cmap("tab10").colors[1:])
    colours = [fixed[c] if c in fixed else next(failure_colours) for c in present]
    category = np.searchsorted(present, codes)
    fig, ax = plt.subplots(figsize=(6.4, 5.0), constrained_layout=True)
    ax.pcolormesh(x, y, category.T, cmap=ListedColormap(colours), vmin=-0.5, vmax=len(present) - 0.5, shading="nearest")
    ax.plot(x[len(x) // 2], y[len(y) // 2], "*", mfc="white", mec="k", ms=12, label="gait")
    handles = [Patch(color=colour, label=names[c]) for c, colour in zip(present, colours)]
    handles.append(ax.lines[-1])
    ax.legend(handles=handles, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=4, frameon=False)
    ax.set_xlabel(COORD_LABELS[coords[0]])
    ax.set_ylabel(COORD_LABELS[coords[1]])
    returned = float(np.mean(codes == RETURNED))
    ax.set_title(title or f"basin slice ({returned:.1%} of the starts return)", fontsize=10)
    return finish(fig, path)
