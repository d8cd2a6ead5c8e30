"""The paper's figures from atlas datasets: what to plot, chosen by the paper's definitions.

``plots/`` draws; this module decides which gaits a figure shows and computes what it
needs (strides) from an atlas dataset written by ``atlas.to_dataset``.
"""

import numpy as np

from ..analysis.atlas import point_params, stable_mask
from ..model.status import PushoffClass, Status


def _by_centrality(mask: np.ndarray) -> list:
    """Indices where ``mask`` holds, nearest the centre of that region first (grid units)."""
    cells = np.argwhere(mask)
    if not len(cells):
        return []
    centre = np.median(cells, axis=0)
    return [tuple(c) for c in cells[np.argsort(np.sum((cells - centre) ** 2, axis=1), kind="stable")]]


def fig3_samples(ds, tries: int = 12) -> list:
    """The paper's sample gaits (a)-(d) of Fig. 3, found in an atlas by their definitions:

    (a) pushoff in single support, starting after the trigger (F_p overtakes F_i later);
    (b) triggered, but F_p never overtakes F_i before heel strike (R2 only);
    (c) pushoff in single support at the trigger instant (F_p > F_i already);
    (d) not triggered in single support (R1).

    (b) and (d): the stable period-1 gait of the kind nearest the middle of its region (the first
    of its ``tries`` most central gaits whose stride walks). (a) and (c) both lie in R3 and are
    told apart only by their strides: up to ``tries`` R3 gaits, taken in order of centrality at
    a stride that spreads them over the region, are drawn, and the first of each kind is kept.
    Returns ``[(label, x, y, Stride)]`` for the kinds the atlas has, x and y the values of its
    two swept coordinates (in dimension order)."""
    from ..hybrid.trajectory import stride

    dims = ds["status"].dims
    stable = stable_mask(ds) & (ds["period"].values == 1)
    klass = ds["pushoff_class"].values
    found = {}

    def sample(index):
        s = stride(ds["fixed_point"].values[index], point_params(ds, index))
        x, y = (float(np.round(ds[d].values[i], 12)) + 0.0 for d, i in zip(dims, index))  # no -1e-16
        return x, y, s

    for label, kind in (("b", PushoffClass.TRIG), ("d", PushoffClass.NONE)):
        for index in _by_centrality(stable & (klass == kind))[:tries]:
            found[label] = sample(index)
            if found[label][2].status == Status.OK:
                break
    r3 = _by_centrality(stable & (klass == PushoffClass.EXT))
    for index in r3[:: max(1, len(r3) // tries)]:  # spread over R3: (a) and (c) lie apart
        x, y, s = sample(index)
        label = "c" if abs(s.pushoff_time - s.trigger_time) <= 1e-6 else "a"
        if s.status == Status.OK and label not in found:
            found[label] = (x, y, s)
        if "a" in found and "c" in found:
            break
    return [(label, *found[label]) for label in "abcd" if label in found and found[label][2].status == Status.OK]


def paper_numbers(ds) -> dict:
    """The numbers the paper reads off its k = 100 atlas (Fig. 3, 4), from an atlas over
    (r0, trig):

    ``extension_r0``: the smallest r0 of a stable gait whose spring extends in single support
    (class R3; paper 0.078 m); ``max_stable_r0_at_trig_-0.19``: the largest r0 with a stable
    gait at the trig nearest -0.19 (paper 0.1435 m); ``max_stable_r0_by_trig``: that largest r0
    for every trig (its jump near -0.4 is the paper's); ``speed_range_p_ssp``: min and max
    speed of stable gaits in r0 > 0.1, -0.4 < trig < -0.1 (paper 0.8-1.2 m/s)."""
    r0, trig = ds["r0"].values, ds["trig"].values
    stable = stable_mask(ds)
    if ds["status"].dims[0] != "r0":
        raise ValueError(f"paper_numbers needs an atlas over (r0, trig), got dims {ds['status'].dims}")
    ext = stable & (ds["pushoff_class"].values == PushoffClass.EXT)
    max_r0 = np.array([r0[stable[:, j]].max() if stable[:, j].any() else np.nan for j in range(len(trig))])
    j19 = int(np.argmin(np.abs(trig + 0.19)))
    region = stable & (r0[:, None] > 0.1) & (trig[None, :] > -0.4) & (trig[None, :] < -0.1)
    speed = ds["speed"].values[region]
    return {
        "extension_r0": float(r0[ext.any(axis=1)].min()) if ext.any() else np.nan,
        "trig_nearest_-0.19": float(trig[j19]),
        "max_stable_r0_at_trig_-0.19": float(max_r0[j19]),
        "max_stable_r0_by_trig": dict(zip(trig.round(6).tolist(), max_r0.tolist())),
        "speed_range_p_ssp": (float(speed.min()), float(speed.max())) if speed.size else (np.nan, np.nan),
    }


def paper_points(ds) -> dict:
    """The paper's sample gaits p1, p2, p3 (Fig. 4), found in an atlas over (r0, trig) by its
    definitions, among stable gaits: p1 the fastest; p2 the fastest at r0 = 0.11 (the nearest
    r0 of the grid); p3 the largest r0 with post-collision pushoff (the spring does not extend
    in single support), the fastest such at that r0. Returns ``{name: (r0, trig, speed,
    mcot)}`` for those the atlas has."""
    r0, trig = ds["r0"].values, ds["trig"].values
    stable = stable_mask(ds)
    speed, mcot = ds["speed"].values, ds["mcot"].values
    masks = {"p1": stable}
    masks["p2"] = stable & (np.arange(len(r0)) == np.argmin(np.abs(r0 - 0.11)))[:, None]
    post = stable & (ds["pushoff_class"].values != PushoffClass.EXT)
    if post.any():
        masks["p3"] = post & (r0 == r0[post.any(axis=1)].max())[:, None]
    out = {}
    for name, mask in masks.items():
        if mask.any():
            i, j = np.unravel_index(np.argmax(np.where(mask, speed, -np.inf)), speed.shape)
            out[name] = (float(r0[i]), float(trig[j]), float(speed[i, j]), float(mcot[i, j]))
    return out


def p_star(ds, speed: float = 1.0, mcot: float = 0.08, window=(0.05, 0.01)):
    """The paper's p* (Fig. 5): a gait "with a wide basin near V = 1 m/s and mCoT = 0.08",
    found as the stable gait with the largest sum of the three scaled basin lengths among
    those with ``|V - speed| <= window[0]`` and ``|mCoT - mcot| <= window[1]`` (the paper adds
    that it is triggered close to the collision: a property to check, not part of the choice).
    ``ds``: an atlas with basins (``basins.atlas_basins``). Returns ``(r0, trig, speed, mcot,
    basin_sum)``, or None when no gait with basins lies in the window."""
    from ..analysis.basins import VARIABLES

    total = sum(ds[v].values for v in VARIABLES)
    near = (
        stable_mask(ds)
        & (np.abs(ds["speed"].values - speed) <= window[0])
        & (np.abs(ds["mcot"].values - mcot) <= window[1])
    )
    score = np.where(near & np.isfinite(total), total, -np.inf)
    if not np.isfinite(score.max()):
        return None
    i, j = np.unravel_index(np.argmax(score), score.shape)
    return (
        float(ds["r0"].values[i]),
        float(ds["trig"].values[j]),
        float(ds["speed"].values[i, j]),
        float(ds["mcot"].values[i, j]),
        float(total[i, j]),
    )
