"""Figures with matplotlib (Agg backend: no screen needed)."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .figures import stable_mask  # noqa: E402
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


def plot_forces(ax, stride: Stride, label: str = ""):
    """One Fig. 3 inset: F_p and F_i over the single support of a stride, the trigger instant
    (dashed) and the pushoff phase (purple) shaded."""
    single = stride.phase < 2
    ax.plot(stride.t[single], stride.F_p[single], color="C3", lw=1.2, label=r"$F_p$")
    ax.plot(stride.t[single], stride.F_i[single], color="C0", lw=1.2, label=r"$F_i$")
    t = stride.t[stride.phase == 1]
    if len(t):
        ax.axvspan(t.min(), t.max(), color=PUSHOFF_COLOUR, alpha=0.3, lw=0)
    if np.isfinite(stride.trigger_time):
        ax.axvline(stride.trigger_time, color="k", ls="--", lw=1)
    ax.set_xlim(0.0, stride.strike_time)
    ax.set_title(label, fontsize=8, loc="left")
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)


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
        from .curves import plot_boundaries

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
    if path is not None:
        fig.savefig(path, dpi=150)
        plt.close(fig)
    return fig


METRIC_LABELS = {"speed": "horizontal speed V [m/s]", "mcot": "mechanical cost of transport mCoT"}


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
    if path is not None:
        fig.savefig(path, dpi=150)
        plt.close(fig)
    return fig


FRONT_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple")


def plot_fronts(models: dict, points: dict | None = None, path=None):
    """Paper Fig. 6: the (mCoT, speed) of every stable gait of each model (``{label: gaits}``,
    gaits a dict with ``speed`` and ``mcot`` arrays, as ``pareto.stable_gaits`` gives), each
    with its Pareto front (fastest at each cost, cheapest at each speed) as a staircase; ``points``
    (``{name: (speed, mcot)}``) marked. Returns the figure."""
    from .pareto import pareto_front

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
    if path is not None:
        fig.savefig(path, dpi=150)
        plt.close(fig)
    return fig


EVENT_MARKERS = {
    "fold": ("s", "fold"),
    "period_doubling": ("o", "PD"),
    "neimark_sacker": ("D", "NS"),
    "pushoff_class": ("^", "class"),
    "boundary": ("X", "boundary"),
    "merge": ("P", "merge"),
}


def plot_bifurcation(cont, path=None, labels: bool = True):
    """A bifurcation diagram of a ``continuation.Continuation``: speed and the per-step
    multiplier ``max |eig(DG^P)|^(1/P)`` (1 at a bifurcation, comparable across periods) of every
    branch against the parameter, stable parts solid and unstable ones dashed, each
    period in its own colour (the paper's S_P colours), the located events marked (and
    labelled with their type). Returns the figure."""
    fig, axes = plt.subplots(2, 1, figsize=(7.0, 6.0), sharex=True, constrained_layout=True)
    shown = set()
    for branch in cont.branches:
        if not branch.points:
            continue
        x = branch.values()
        colour = PERIOD_COLOURS.get(branch.period, "k")
        stable = np.array([pt.stable for pt in branch.points])
        per_step = [pt.max_abs_eig ** (1 / branch.period) for pt in branch.points]
        for ax, y in zip(axes, ([pt.speed for pt in branch.points], per_step)):
            y = np.asarray(y)
            for flag, style in ((True, "-"), (False, "--")):
                # Each piece includes its neighbours' ends so stable and unstable pieces join.
                keep = stable == flag
                keep = keep | np.r_[keep[1:], False] | np.r_[False, keep[:-1]]
                ax.plot(x, np.where(keep, y, np.nan), style, color=colour, lw=1.6)
        label = f"period {branch.period}"
        if label not in shown:
            axes[0].plot([], [], "-", color=colour, label=label)
            shown.add(label)
    for event in cont.events:
        if event.point is None:
            continue
        marker, text = EVENT_MARKERS[event.type]
        for ax, y in zip(axes, (event.point.speed, event.point.max_abs_eig ** (1 / event.point.period))):
            ax.plot(event.value, y, marker, mfc="white", mec="k", ms=6, zorder=5)
            if labels and event.type != "merge":  # a merge sits on the doubling it ends at
                ax.annotate(text, (event.value, y), xytext=(3, 4), textcoords="offset points", fontsize=7)
    axes[0].plot([], [], "k-", label="stable")
    axes[0].plot([], [], "k--", label="unstable")
    axes[1].axhline(1.0, color="0.5", lw=0.8)
    axes[0].set_ylabel(METRIC_LABELS["speed"])
    axes[1].set_ylabel(r"per step: max $|\lambda(DG^P)|^{1/P}$")
    axes[1].set_xlabel(cont.parameter)
    axes[0].legend(fontsize=8, loc="best")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].set_title(f"gait branches along {cont.parameter}", fontsize=10)
    if path is not None:
        fig.savefig(path, dpi=150)
        plt.close(fig)
    return fig
