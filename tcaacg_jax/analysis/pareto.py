"""Speed / cost trade-offs of a set of gaits: Pareto fronts and their comparison (paper Fig. 6).

A gait a dominates a gait b when it is at least as fast and at most as costly,
``V_a >= V_b`` and ``mCoT_a <= mCoT_b``, and strictly better in one of the two. The Pareto
front is the set of gaits no other gait dominates: the fastest at each cost and the cheapest at
each speed.
"""

import numpy as np

from .atlas import stable_mask


def pareto_front(speed, mcot) -> np.ndarray:
    """Indices of the non-dominated points of ``(speed, mcot)`` (1-D arrays of equal length,
    NaN entries ignored), in order of increasing mCoT (and speed).

    A sweep in order of increasing mCoT: a point is on the front when it is faster than every
    point of strictly lower cost, and the fastest of those of equal cost (equal points all
    stay: none dominates another)."""
    speed, mcot = np.asarray(speed, np.float64), np.asarray(mcot, np.float64)
    if speed.shape != mcot.shape or speed.ndim != 1:
        raise ValueError(f"speed and mcot must be 1-D arrays of equal length, got shapes {speed.shape}, {mcot.shape}")
    valid = np.flatnonzero(np.isfinite(speed) & np.isfinite(mcot))
    order = valid[np.lexsort((-speed[valid], mcot[valid]))]
    front, best = [], -np.inf  # best: the top speed among points of strictly lower cost
    start = 0
    while start < len(order):
        stop = start
        while stop < len(order) and mcot[order[stop]] == mcot[order[start]]:
            stop += 1
        group = order[start:stop]
        top = speed[group[0]]
        if top > best:
            front.extend(i for i in group if speed[i] == top)
        best = max(best, top)
        start = stop
    return np.asarray(front, np.int64)


def stable_gaits(ds) -> dict:
    """The stable gaits of an atlas as flat arrays: ``speed``, ``mcot`` and one array per swept
    coordinate (the walker of each gait)."""
    mask = stable_mask(ds)
    dims = ds["status"].dims
    grid = np.meshgrid(*(ds[d].values for d in dims), indexing="ij")
    out = {d: g[mask] for d, g in zip(dims, grid)}
    out.update(speed=ds["speed"].values[mask], mcot=ds["mcot"].values[mask])
    return out


def cheapest_at_speed(speed, mcot, v) -> np.ndarray:
    """The least mCoT over gaits with speed >= each of ``v`` (NaN where none is that fast)."""
    speed, mcot = np.asarray(speed, np.float64), np.asarray(mcot, np.float64)
    return np.array([mcot[speed >= x].min() if np.any(speed >= x) else np.nan for x in np.atleast_1d(v)])


def fastest_at_cost(speed, mcot, c) -> np.ndarray:
    """The top speed over gaits with mCoT <= each of ``c`` (NaN where none is that cheap)."""
    speed, mcot = np.asarray(speed, np.float64), np.asarray(mcot, np.float64)
    return np.array([speed[mcot <= x].max() if np.any(mcot <= x) else np.nan for x in np.atleast_1d(c)])


def compare_fronts(a: dict, b: dict, n: int = 101) -> dict:
    """How front ``a`` compares with front ``b`` (dicts with ``speed`` and ``mcot`` arrays, e.g.
    from ``stable_gaits``), over the speeds and costs both reach.

    ``speeds``: n speeds spanning the overlap of the two speed ranges; ``mcot_a``, ``mcot_b``:
    the cheapest gait of each at least that fast; ``cheaper_fraction``: the fraction of those
    speeds where a is strictly cheaper. ``costs``, ``speed_a``, ``speed_b``,
    ``faster_fraction``: the same for the top speed at each cost cap over the overlap of the
    two mCoT ranges."""
    lo, hi = max(np.min(a["speed"]), np.min(b["speed"])), min(np.max(a["speed"]), np.max(b["speed"]))
    speeds = np.linspace(lo, hi, n) if lo < hi else np.array([])
    mcot_a, mcot_b = cheapest_at_speed(a["speed"], a["mcot"], speeds), cheapest_at_speed(b["speed"], b["mcot"], speeds)
    lo, hi = max(np.min(a["mcot"]), np.min(b["mcot"])), min(np.max(a["mcot"]), np.max(b["mcot"]))
    costs = np.linspace(lo, hi, n) if lo < hi else np.array([])
    speed_a, speed_b = fastest_at_cost(a["speed"], a["mcot"], costs), fastest_at_cost(b["speed"], b["mcot"], costs)
    return {
        "speeds": speeds,
        "mcot_a": mcot_a,
        "mcot_b": mcot_b,
        "cheaper_fraction": float(np.mean(mcot_a < mcot_b)) if speeds.size else np.nan,
        "costs": costs,
        "speed_a": speed_a,
        "speed_b": speed_b,
        "faster_fraction": float(np.mean(speed_a > speed_b)) if costs.size else np.nan,
    }
