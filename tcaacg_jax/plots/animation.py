"""The walker in motion: an animation of its gait drawn from the dense strides.

Each frame shows the slope, both legs, the hip mass, the stance ankle spring as a coil whose
length is the spring's extension r(t) (the leg is the rigid part of length l above it), the
phase (SS, SSP, DS) and the time, and beside it the propulsive and impeding forces F_p, F_i on
the stance spring over the current stride with a cursor at the frame's time. The trigger
instant and the start of pushoff are flagged at the stance toe. Frames are at ``fps`` of the
gait's own time, so a GIF or MP4 plays in real time.

Positions are in the slope frame of docs/model.md ("Conventions": x along the slope, y along
its upward normal, the stance toe of the first stride at the origin) and are tilted by the
slope for drawing, so the ground descends to the right and gravity points down the page.
"""

import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..hybrid.poincare import DEFAULT_CONFIG, poincare_map
from ..hybrid.solver import SolverConfig
from ..hybrid.trajectory import Stride, stride
from ..model.geometry import u
from ..model.spring import spring_force
from ..model.status import STATUS_NAMES, Status
from .palette import DS_COLOUR, PUSHOFF_COLOUR

PHASE_NAMES = ("SS", "SSP", "DS")
FORMATS = (".gif", ".mp4")
FLASH = 0.15  # how long [s] the trigger and pushoff flags stay up after their instant


def walk_strides(
    q, params, steps: int, points_per_phase: int = 60, config: SolverConfig = DEFAULT_CONFIG
) -> list[Stride]:
    """The dense strides of ``steps`` steps of the walker from liftoff.

    ``q``: one liftoff state (shape ``(3,)``), stepped by ``poincare_map``, or the P states of a
    periodic orbit in order (shape ``(P, 3)``, e.g. ``Gait.orbit``), whose strides are taken
    once and repeated. The list ends early at a stride that fails (the walker falls)."""
    q = np.asarray(q, np.float64)
    if q.ndim == 2:
        cycle = [stride(state, params, points_per_phase, config) for state in q]
        out = [cycle[i % len(cycle)] for i in range(steps)]
        failed = [i for i, s in enumerate(out) if s.status != Status.OK]
        return out[: failed[0] + 1] if failed else out
    out = []
    for _ in range(steps):
        out.append(stride(q, params, points_per_phase, config))
        if out[-1].status != Status.OK:
            break
        q = np.asarray(poincare_map(q, params, config)[0])
    return out


@dataclass(frozen=True)
class Frames:
    """The walker at each frame (numpy arrays; positions [m] in the slope frame, shape ``(n, 2)``).

    ``t`` [s] since the first liftoff; ``step`` the stride each frame lies in and ``local_t``
    [s] the time since that stride's liftoff; ``phase`` 0 = SS, 1 = SSP, 2 = DS; ``toe`` the
    stance toe (the rear toe in double support), ``hip``, ``foot`` the swing foot (the front
    toe in double support); ``r`` the stance (rear) spring's extension, the coil's length."""

    t: np.ndarray
    step: np.ndarray
    local_t: np.ndarray
    phase: np.ndarray
    toe: np.ndarray
    hip: np.ndarray
    foot: np.ndarray
    r: np.ndarray
    theta_s: np.ndarray
    theta_n: np.ndarray


def frame_times(strides: list[Stride], fps: float) -> np.ndarray:
    """Frame times ``k / fps`` [s] from the first liftoff to the end of the last stride."""
    total = sum(float(s.t[-1]) for s in strides)
    return np.arange(int(np.floor(total * fps + 1e-9)) + 1) / fps


def walker_frames(strides: list[Stride], params, fps: float) -> Frames:
    """Sample the strides at ``frame_times`` (linear interpolation between the stride's
    samples) and place the legs: hip ``= toe + (l + r) u(theta_s)``, foot ``= hip - l
    u(theta_n)`` (``geometry.u``). Each stride's stance toe is where the previous stride's
    front foot stood at its liftoff."""
    l = float(params.l)
    starts = np.concatenate([[0.0], np.cumsum([s.t[-1] for s in strides])])
    times = frame_times(strides, fps)
    toe_x = 0.0
    columns = {name: [] for name in ("step", "local_t", "phase", "toe_x", "r", "theta_s", "theta_n")}
    for i, s in enumerate(strides):
        last = i == len(strides) - 1
        tau = times[(times >= starts[i]) & ((times < starts[i + 1]) | last)] - starts[i]
        tau = np.minimum(tau, s.t[-1])
        # the sample at or before each time; repeated times (event instants) resolve to the later segment
        j = np.clip(np.searchsorted(s.t, tau, side="right") - 1, 0, len(s.t) - 2)
        dt = s.t[j + 1] - s.t[j]
        w = np.where(dt > 0, (tau - s.t[j]) / np.where(dt > 0, dt, 1.0), 0.0)
        for name in ("r", "theta_s", "theta_n"):
            a = getattr(s, name)
            columns[name].append(a[j] + w * (a[j + 1] - a[j]))
        columns["phase"].append(np.where(w >= 1.0, s.phase[j + 1], s.phase[j]))
        columns["step"].append(np.full(len(tau), i))
        columns["local_t"].append(tau)
        columns["toe_x"].append(np.full(len(tau), toe_x))
        end_hip = (l + s.r[-1]) * np.asarray(u(s.theta_s[-1]))
        toe_x += float(end_hip[0] - l * np.asarray(u(s.theta_n[-1]))[0])
    c = {name: np.concatenate(v) for name, v in columns.items()}
    toe = np.stack([c["toe_x"], np.zeros_like(c["toe_x"])], axis=1)
    hip = toe + (l + c["r"])[:, None] * np.asarray(u(c["theta_s"]))
    foot = hip - l * np.asarray(u(c["theta_n"]))
    return Frames(
        t=times,
        step=c["step"],
        local_t=c["local_t"],
        phase=c["phase"].astype(int),
        toe=toe,
        hip=hip,
        foot=foot,
        r=c["r"],
        theta_s=c["theta_s"],
        theta_n=c["theta_n"],
    )


def coil(start, direction, length, width, turns: int = 6):
    """A zigzag of ``turns`` turns from ``start`` along the unit vector ``direction``,
    ``length`` long and ``width`` wide: shape ``(2 turns + 2, 2)``; its first and last points
    are its ends."""
    normal = np.array([-direction[1], direction[0]])
    s = np.linspace(0.0, 1.0, 2 * turns + 2)
    side = np.zeros_like(s)
    side[1:-1] = np.where(np.arange(2 * turns) % 2 == 0, 0.5, -0.5) * width
    return start + np.outer(s * length, direction) + np.outer(side, normal)


class WalkerAnimation:
    """The figure of the animation and its artists; ``draw(k)`` sets them to frame ``k``.

    ``strides`` from ``walk_strides``; ``params`` the walker; frames at ``fps`` frames per
    second of the gait's time. ``coil_line`` is the spring's zigzag (its end points are the
    stance toe and the bottom of the rigid leg, ``r`` apart)."""

    def __init__(self, strides: list[Stride], params, fps: float = 25.0, figsize=(8.0, 3.0), dpi: int = 72):
        self.strides, self.params, self.fps, self.dpi = strides, params, fps, dpi
        self.frames = walker_frames(strides, params, fps)
        self.spring = params.mode == "spring"
        gamma = float(params.slope)
        self._tilt = np.array([[np.cos(gamma), np.sin(gamma)], [-np.sin(gamma), np.cos(gamma)]])
        l = float(params.l)
        import matplotlib.pyplot as plt  # here, so that importing the package (which exports animate) loads no pyplot

        self.fig = plt.figure(figsize=figsize, dpi=dpi)
        grid = self.fig.add_gridspec(
            1, 2, width_ratios=(1.7, 1.0), left=0.01, right=0.98, bottom=0.16, top=0.88, wspace=0.22
        )
        ax = self.fig.add_subplot(grid[0])
        self.ax, self.panel = ax, self.fig.add_subplot(grid[1])
        ax.set_aspect("equal")
        ax.axis("off")
        # the slope, hatched every l/10 so that the ground visibly passes under a followed walker
        x0, x1 = -1.5 * l, float(self.frames.foot[:, 0].max()) + 1.5 * l
        ax.plot(*self._draw(np.array([[x0, 0.0], [x1, 0.0]])).T, color="0.3", lw=1.5)
        ticks = np.arange(x0, x1, 0.1 * l)
        for x in ticks:
            ax.plot(*self._draw(np.array([[x, 0.0], [x - 0.04 * l, -0.05 * l]])).T, color="0.6", lw=0.8)
        self.stance_leg = ax.plot([], [], color="k", lw=3, solid_capstyle="round")[0]
        self.coil_line = ax.plot([], [], color="C3", lw=1.5)[0]
        self.swing_leg = ax.plot([], [], color="0.45", lw=3, solid_capstyle="round")[0]
        self.hip = ax.plot([], [], "o", color="k", ms=11)[0]
        self.flag = ax.text(0, 0, "", ha="center", va="top", fontsize=9, fontweight="bold")
        self.label = ax.text(
            0.02, 0.98, "", transform=ax.transAxes, ha="left", va="top", fontsize=10, family="monospace"
        )
        # the view follows the hip: 1.42 l high (ground to above the hip), as wide as the panel allows
        box = ax.get_position(original=True)
        self._view = 0.5 * 1.42 * l * (box.width * figsize[0]) / (box.height * figsize[1])
        self._panel_step = -1
        self._setup_panel()

    def _draw(self, points):
        """Slope-frame points ``(..., 2)`` in drawing coordinates (tilted by the slope)."""
        return np.asarray(points) @ self._tilt.T

    def _forces(self, s: Stride):
        """The panel's two curves over the single support of ``s``: F_p and F_i; for rigid
        legs (no spring) the centrifugal push m_b L theta_s'^2 (F_p without the spring's term)."""
        single = s.phase < 2
        push = s.F_p if self.spring else s.F_p - np.asarray(spring_force(s.r, self.params))
        return s.t[single], push[single], s.F_i[single]

    def _setup_panel(self):
        ax = self.panel
        ax.set_xlabel("time since liftoff [s]", fontsize=8)
        ax.set_ylabel("force on the stance leg [N]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        push_label = r"$F_p$" if self.spring else r"$m_b L\dot\theta_s^2$"
        self.push_line = ax.plot([], [], color="C3", lw=1.3, label=push_label)[0]
        self.impede_line = ax.plot([], [], color="C0", lw=1.3, label=r"$F_i$")[0]
        self.cursor = ax.axvline(0.0, color="k", lw=1)
        # in the legend only what some stride has: a trigger instant, pushoff in SS, double support
        has = lambda test: any(test(s) for s in self.strides)
        label = lambda text, shown: text if shown else "_nolegend_"
        trigger = label("trigger", has(lambda s: np.isfinite(s.trigger_time)))
        self.trigger_mark = ax.axvline(np.nan, color="C1", ls="--", lw=1, label=trigger)
        ssp = label("SSP", has(lambda s: np.any(s.phase == 1)))
        self.pushoff_span = ax.axvspan(0, 0, color=PUSHOFF_COLOUR, alpha=0.3, lw=0, label=ssp)
        self.ds_span = ax.axvspan(
            0, 0, color=DS_COLOUR, alpha=0.6, lw=0, label=label("DS", has(lambda s: np.any(s.phase == 2)))
        )
        ax.legend(fontsize=7, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=5, frameon=False, handlelength=1.2)
        values = np.concatenate([np.concatenate(self._forces(s)[1:]) for s in self.strides])
        values = values[np.isfinite(values)]
        pad = 0.08 * (values.max() - values.min() + 1e-9)
        ax.set_ylim(values.min() - pad, values.max() + pad)
        ax.set_xlim(0.0, max(s.t[-1] for s in self.strides))

    def _show_stride(self, i: int):
        s = self.strides[i]
        t, push, impede = self._forces(s)
        self.push_line.set_data(t, push)
        self.impede_line.set_data(t, impede)
        self.trigger_mark.set_xdata([s.trigger_time] * 2)
        for span, phase in ((self.pushoff_span, 1), (self.ds_span, 2)):
            ts = s.t[s.phase == phase]
            lo, hi = (ts.min(), ts.max()) if len(ts) else (0.0, 0.0)
            span.set_x(lo)
            span.set_width(hi - lo)
        self._panel_step = i

    def draw(self, k: int):
        """Set every artist to frame ``k``; returns the artists."""
        f, l = self.frames, float(self.params.l)
        i, tau, phase = int(f.step[k]), float(f.local_t[k]), int(f.phase[k])
        s = self.strides[i]
        if i != self._panel_step:
            self._show_stride(i)
        direction = np.asarray(u(f.theta_s[k]))
        ankle = f.toe[k] + f.r[k] * direction
        self.coil_line.set_data(*self._draw(coil(f.toe[k], direction, f.r[k], 0.08 * l)).T)
        self.stance_leg.set_data(*self._draw(np.stack([ankle, f.hip[k]])).T)
        self.swing_leg.set_data(*self._draw(np.stack([f.hip[k], f.foot[k]])).T)
        self.hip.set_data(*self._draw(f.hip[k][None]).T)
        # the stance leg's colour: black while latched, orange once enabled, purple while the spring extends
        extending = self.spring and f.r[k] > 0 and phase > 0
        enabled = self.spring and tau >= s.trigger_time
        self.stance_leg.set_color(PUSHOFF_COLOUR if extending else "C1" if enabled else "k")
        flags = []
        if 0.0 <= tau - s.trigger_time < FLASH:
            flags.append(("trigger", "C1"))
        if self.params.mode != "passive" and 0.0 <= tau - s.pushoff_time < FLASH:
            flags.append(("pushoff" if self.spring else "impulse", PUSHOFF_COLOUR))
        self.flag.set_text(" + ".join(name for name, _ in flags))
        self.flag.set_color(flags[-1][1] if flags else "k")
        self.flag.set_position(self._draw(f.toe[k] - np.array([0.0, 0.03 * l])))
        text = f"{PHASE_NAMES[phase]:3s}  t = {f.t[k]:5.2f} s  step {i + 1}"
        if s.status != Status.OK:  # the stride that fails, and how
            text += f"  ends: {STATUS_NAMES[s.status]}"
        self.label.set_text(text)
        self.cursor.set_xdata([tau] * 2)
        centre = self._draw(f.hip[k])[0]
        ground = -centre * np.tan(float(self.params.slope))
        self.ax.set_xlim(centre - self._view, centre + self._view)
        self.ax.set_ylim(ground - 0.12 * l, ground + 1.3 * l)
        return [self.coil_line, self.stance_leg, self.swing_leg, self.hip, self.flag, self.label, self.cursor]

    def save(self, path, progress=None):
        """Write the animation to ``path`` (``.gif`` through Pillow, ``.mp4`` through ffmpeg,
        which must be on the PATH) and close the figure. ``progress(i, n)`` is called per frame."""
        import matplotlib.pyplot as plt
        from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter

        writer = PillowWriter(fps=self.fps) if Path(path).suffix.lower() == ".gif" else FFMpegWriter(fps=self.fps)
        anim = FuncAnimation(self.fig, self.draw, frames=len(self.frames.t), blit=False)
        anim.save(str(path), writer=writer, dpi=self.dpi, progress_callback=progress)
        plt.close(self.fig)


def check_format(path) -> None:
    """Raise ValueError unless ``path`` ends in ``.gif``, or in ``.mp4`` with ffmpeg on the PATH."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"an animation is written as .gif or .mp4, got {str(path)!r}")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise ValueError("writing .mp4 needs ffmpeg on the PATH (not found); write a .gif instead")


def animate(
    q,
    params,
    steps: int,
    path,
    fps: float = 25.0,
    figsize=(8.0, 3.0),
    dpi: int = 72,
    points_per_phase: int = 60,
    config: SolverConfig = DEFAULT_CONFIG,
    progress=None,
) -> Frames:
    """Animate ``steps`` steps of the walker ``params`` from ``q`` to ``path`` (``.gif``, or
    ``.mp4`` with ffmpeg), in real time at ``fps`` frames per second; returns the frames drawn.

    ``q`` is a liftoff state (shape ``(3,)``) or a periodic orbit's states (``Gait.orbit``,
    shape ``(P, 3)``): see ``walk_strides``. The file is ``figsize * dpi`` pixels."""
    check_format(path)
    strides = walk_strides(q, params, steps, points_per_phase, config)
    movie = WalkerAnimation(strides, params, fps, figsize, dpi)
    movie.save(path, progress)
    return movie.frames
