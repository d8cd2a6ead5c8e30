"""Figures with matplotlib (Agg backend: no screen needed)."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .simulate import Stride  # noqa: E402
from .status import PUSHOFF_CLASS_NAMES  # noqa: E402

PUSHOFF_COLOUR = "#9b59b6"  # the paper's semi-transparent purple for single support pushoff
DS_COLOUR = "0.85"


def _shade(ax, stride: Stride):
    for phase, colour, label in ((1, PUSHOFF_COLOUR, "pushoff (SSP)"), (2, DS_COLOUR, "double support")):
        t = stride.t[stride.phase == phase]
        if len(t):
            ax.axvspan(t.min(), t.max(), color=colour, alpha=0.3, lw=0, label=label)
    if np.isfinite(stride.trigger_time):
        ax.axvline(stride.trigger_time, color="k", ls="--", lw=1, label="trigger")


def plot_stride(stride: Stride, title: str = "", path=None):
    """The stride of the paper's Fig. 3 insets: leg angles, spring extension, and the
    propulsive vs impeding force on the spring, with the trigger instant (dashed) and the
    pushoff phase (purple) and double support (grey) shaded. Returns the figure."""
    fig, axes = plt.subplots(3, 1, figsize=(6.0, 6.4), sharex=True, constrained_layout=True)
    ax = axes[0]
    ax.plot(stride.t, stride.theta_s, label=r"$\theta_s$ (stance)")
    ax.plot(stride.t, stride.theta_n, label=r"$\theta_n$ (swing)")
    ax.set_ylabel("angle [rad]")
    ax = axes[1]
    ax.plot(stride.t, 1e3 * stride.r, color="C2")
    ax.set_ylabel("spring extension r [mm]")
    ax = axes[2]
    ax.plot(stride.t, stride.F_p, color="C3", label=r"$F_p$ (propulsive)")
    ax.plot(stride.t, stride.F_i, color="C0", label=r"$F_i$ (impeding)")
    ax.set_ylabel("force [N]")
    ax.set_xlabel("time since liftoff [s]")
    for ax in axes:
        _shade(ax, stride)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    axes[2].legend(fontsize=8, loc="best")
    klass = PUSHOFF_CLASS_NAMES[stride.pushoff_class]
    axes[0].set_title(title or f"one stride (pushoff class: {klass})", fontsize=10)
    if path is not None:
        fig.savefig(path, dpi=150)
        plt.close(fig)
    return fig


PERIOD_COLOURS = {1: "teal", 2: "cyan", 4: "olive", 8: "orange"}  # the paper's S_1, S_2, S_4, S_8


def plot_atlas(ds, path=None):
    """Period regions S_1/S_2/S_4/S_8 of an atlas dataset in the paper's colours (stable gaits
    only; white: no stable gait), with the R2 (spring enabled in single support) and R3 (spring
    extending in single support) boundaries. Returns the figure."""
    from matplotlib.colors import ListedColormap

    y_name, x_name = ds["status"].dims
    x, y = ds[x_name].values, ds[y_name].values
    walking = (ds["status"].values == 0) & (ds["max_abs_eig"].values < 1)
    period = np.where(walking, ds["period"].values, 0)
    category = np.select([period == p for p in PERIOD_COLOURS], list(range(1, 5)), 0)
    fig, ax = plt.subplots(figsize=(6.4, 4.8), constrained_layout=True)
    cmap = ListedColormap(["white"] + list(PERIOD_COLOURS.values()))
    ax.pcolormesh(x, y, category, cmap=cmap, vmin=-0.5, vmax=4.5, shading="nearest")
    klass = np.where(walking, ds["pushoff_class"].values, np.nan)
    if len(x) > 1 and len(y) > 1:
        for level, style, label in ((0.5, "--", "R2: enabled in SS"), (1.5, "-", "R3: extending in SS")):
            if np.nanmin(klass) < level < np.nanmax(klass):
                ax.contour(x, y, np.nan_to_num(klass, nan=-1.0), levels=[level], colors="k", linestyles=style)
                ax.plot([], [], "k" + style, label=label)
    for p, colour in PERIOD_COLOURS.items():
        ax.fill_between([], [], color=colour, label=f"$S_{p}$: stable period {p}")
    ax.set_xlabel(x_name)
    ax.set_ylabel(y_name)
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title(f"stable gaits ({ds.attrs.get('mode', '')}, k = {ds.attrs.get('k', '')} N/m)", fontsize=10)
    if path is not None:
        fig.savefig(path, dpi=150)
        plt.close(fig)
    return fig
