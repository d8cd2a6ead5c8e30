"""Bifurcation diagrams of one-parameter continuations, and two-parameter curves over an atlas."""

import matplotlib.pyplot as plt
import numpy as np

from ..analysis.curves import LABELS, TwoParameter
from .common import finish
from .palette import METRIC_LABELS, PERIOD_COLOURS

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
    return finish(fig, path)


def plot_boundaries(ax, curves, x: str = "r0", y: str = "trig"):
    """Draw ``curves`` (``BifurcationCurve``s or their dicts, or a ``TwoParameter``) on ``ax`` with the field
    ``x`` along x and ``y`` along y (Fig. 3: r0 [m], trig [rad]), solid lines, labelled "PD"
    (black) and "fold" (dark red) once each. Returns ``ax``."""
    curves = curves.curves if isinstance(curves, TwoParameter) else curves
    colours = {"period_doubling": "k", "fold": "darkred"}
    shown = set()
    for c in curves:
        # A curve, or its ``as_dict()`` (as ``tcaacg continue --two-param --json`` prints it).
        kind, fields, v = (
            (c["type"], c["fields"], np.array([pt["values"] for pt in c["points"]]).reshape(-1, 2))
            if isinstance(c, dict)
            else (c.type, [c.field1, c.field2], c.values())
        )
        if not len(v) or set(fields) != {x, y}:
            continue
        v = v if fields[0] == x else v[:, ::-1]
        label = LABELS[kind] if kind not in shown else None
        ax.plot(v[:, 0], v[:, 1], "-", color=colours[kind], lw=1.4, label=label)
        shown.add(kind)
    return ax
