"""Finding a walker's gait from nothing: what ``tcaacg walk`` does (docs/model.md, "Finding gaits").

Iterate the map from a start until the walk settles, else walk from a coarse set of starts on
the section at once, else Newton from the starts that walked; then refine the orbit with
``gait.fixed_point`` and measure it (``Gait``). Basins are small, so a single start finds
little.
"""

from dataclasses import dataclass, field

import jax
import numpy as np

from ..hybrid.blocks import blocks
from ..hybrid.poincare import DEFAULT_CONFIG
from ..hybrid.solver import SolverConfig
from ..hybrid.trajectory import simulate
from ..model.guards import time_scale
from ..model.liftoff import min_swing_angle
from ..model.status import PUSHOFF_CLASS_NAMES, Status
from .batches import newton, walks
from .gait import NEWTON_MAX_ITER, NEWTON_TOL, PERIODS, fixed_point, settled_period

NEWTON_BLOCK = 32  # starts per compiled Newton block of find_gait's last resort


def default_start(params) -> np.ndarray:
    """A liftoff state typical of real gaits (docs/model.md, "Finding gaits"): theta_s' ~ 0.4 sqrt(g/l), the
    stance leg starting at -0.3 rad, the swing leg leaving at theta_s' / 2 backwards."""
    params = params.on_host()
    w = 0.4 / float(time_scale(params))
    theta_n = float(np.arccos(np.cos(0.3) * params.l / (params.l + params.r0_eff)))
    return np.array([w, theta_n, 0.6 * w])


def coarse_starts(params, n: int = 7) -> np.ndarray:
    """An ``n^3`` grid of liftoff states over the ranges where gaits lie (docs/model.md, "Finding gaits")."""
    params = params.on_host()
    w = 1.0 / float(time_scale(params))
    lo = float(min_swing_angle(params))
    grid = np.meshgrid(
        np.linspace(0.05, 0.6, n) * w, lo + np.linspace(0.01, 0.35, n), np.linspace(-0.6, 0.6, n) * w, indexing="ij"
    )
    return np.stack([g.ravel() for g in grid], axis=1)


@dataclass
class Gait:
    """A walking gait of period ``period`` (0 when none was found): ``orbit`` holds its P
    liftoff states, ``fixed_point`` the one with the smallest theta_s'; per-step quantities
    are averaged over the period. ``status`` is ``"ok"`` or ``"no_gait"``."""

    status: str
    period: int = 0
    fixed_point: list = field(default_factory=list)
    orbit: list = field(default_factory=list)
    max_abs_eig: float = float("nan")
    eigenvalues: list = field(default_factory=list)
    speed: float = float("nan")
    mcot: float = float("nan")
    step_length: float = float("nan")
    step_time: float = float("nan")
    pushoff_class: str = ""
    residual: float = float("nan")
    search: str = ""

    def as_dict(self) -> dict:
        out = {
            "status": self.status,
            "period": self.period,
            "fixed_point": self.fixed_point,
            "max_abs_eig": self.max_abs_eig,
            "speed": self.speed,
            "mcot": self.mcot,
            "step_length": self.step_length,
            "step_time": self.step_time,
            "pushoff_class": self.pushoff_class,
            "eigenvalues": [[float(np.real(e)), float(np.imag(e))] for e in self.eigenvalues],
            "residual": self.residual,
            "search": self.search,
        }
        if self.period > 1:
            out["orbit"] = self.orbit
        return out


def describe(q, params, period: int, config: SolverConfig = DEFAULT_CONFIG, search: str = "") -> Gait:
    """Refine the period-P orbit through ``q`` by Newton and measure it. An orbit that is one of
    a shorter period (a slowly settling walk near a period doubling can pass the period-2 test
    first) is refined and reported with its own period."""
    fp = fixed_point(np.asarray(q, np.float64), params, period, config)
    if not bool(fp.converged):
        return Gait(status="no_gait", search=search + f"; Newton on G^{period} did not converge")
    # On the host: indexing and means of device arrays would each compile a program of their own.
    orbit, infos = jax.tree_util.tree_map(np.asarray, fp.orbit)
    if period > 1 and np.max(np.abs(orbit[period // 2] - orbit[0])) <= 1e-7:
        return describe(fp.q, params, period // 2, config, search)
    first = int(np.argmin(orbit[:, 0]))
    classes = [PUSHOFF_CLASS_NAMES[int(c)] for c in infos.pushoff_class]
    classes = classes[first:] + classes[:first]
    return Gait(
        status="ok",
        period=period,
        fixed_point=orbit[first].tolist(),
        orbit=np.roll(orbit, -first, axis=0).tolist(),
        max_abs_eig=float(fp.max_abs_eig),
        eigenvalues=list(np.asarray(fp.eigenvalues)),
        speed=float(np.mean(infos.speed)),
        mcot=float(np.mean(infos.mcot)),
        step_length=float(np.mean(infos.step_length)),
        step_time=float(np.mean(infos.step_time)),
        pushoff_class=classes[0] if len(set(classes)) == 1 else "/".join(classes),
        residual=float(fp.residual),
        search=search,
    )


def find_gait(
    params, q0=None, n_steps: int = 150, grid: int = 7, tol: float = 1e-6, config: SolverConfig = DEFAULT_CONFIG
) -> Gait:
    """Find the walker's stable gait of period 1, 2, 4 or 8.

    Walk ``n_steps`` from ``q0`` (default ``default_start``); if the walk settles (to ``tol``)
    refine its orbit with Newton. Otherwise walk from each of ``grid^3`` coarse starts (in
    vmapped blocks) and refine the first settled orbit of the shortest period. If no walk
    settles, Newton from the starts that kept walking finds period-1 fixed points; a stable one
    is returned, otherwise ``status = "no_gait"``.

    A walker with no energy put in (``energy_per_step`` 0) and no downhill slope has no gait, and
    none is searched: over a periodic step the heel strike's loss, positive for any step of
    nonzero length, must equal the work put in, so the only periodic motion is standing still
    (Newton can converge towards it: steps of 1 mm at 1 mm/s, |lambda| within 1e-5 of 1)."""
    if float(params.on_host().energy_per_step) <= 0 and float(params.slope) <= 0:
        return Gait(status="no_gait", search="nothing powers the walker (no energy put in, no downhill slope)")
    q0 = default_start(params) if q0 is None else np.asarray(q0, np.float64)
    qs, infos = jax.tree_util.tree_map(np.asarray, simulate(q0, params, n_steps, config))
    if int(infos.status[-1]) == Status.OK and (period := settled_period(qs, tol)):
        return describe(qs[-1], params, period, config, search="settled from the start state")

    starts = coarse_starts(params, grid)
    # Walks that stop at their first failure or once settled (the batch ends when every walk
    # has); the last 17 states decide the period, the first steps' statuses who walked.
    rows = jax.tree_util.tree_map(lambda x: np.broadcast_to(np.asarray(x), (len(starts),)), params)
    count = np.full(len(starts), n_steps)
    tails, winfos, last = walks(starts, rows, count, np.full(len(starts), tol), config)
    periods = np.array([settled_period(w, tol) if s == Status.OK else 0 for w, s in zip(tails, last)])
    for period in PERIODS:
        hits = np.nonzero(periods == period)[0]
        if len(hits):
            gait = describe(
                tails[hits[0], -1],
                params,
                period,
                config,
                search=f"settled from {len(hits)} of {len(starts)} coarse starts",
            )
            if gait.status == "ok":
                return gait

    walked = np.all(np.asarray(winfos.status[:, :3]) == Status.OK, axis=1)  # rows after a failure stay zero
    if not walked.any():
        return Gait(status="no_gait", search="no coarse start walked three steps")
    # Newton from the starts that walked, NEWTON_BLOCK at a time (the attractor search's Newton:
    # one compiled shape for any count), until a block gives a stable fixed point.
    unstable = 0
    tried = np.flatnonzero(walked)
    for block, _ in blocks(tried, NEWTON_BLOCK):
        fps, _ = newton(
            starts[block],
            jax.tree_util.tree_map(lambda x: x[block], rows),
            config,
            NEWTON_TOL,
            NEWTON_MAX_ITER,
            NEWTON_BLOCK,
        )
        good = fps.converged & (fps.max_abs_eig < 1)
        if good.any():
            return describe(fps.q[np.argmax(good)], params, 1, config, search="Newton from coarse starts")
        unstable += int(np.sum(fps.converged))
    return Gait(status="no_gait", search=f"no walk settled; Newton found {unstable} unstable period-1 fixed points")
