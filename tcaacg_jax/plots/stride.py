"""One stride: leg angles, spring extension and the forces on the spring (the paper's Fig. 3 insets)."""

import matplotlib.pyplot as plt
import numpy as np

from ..hybrid.trajectory import Stride
from ..model.status import PUSHOFF_CLASS_NAMES
from .common import finish
from .palette import DS_COLOUR, PUSHOFF_COLOUR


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
    return finish(fig, path)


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
