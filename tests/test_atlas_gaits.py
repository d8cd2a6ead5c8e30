"""The atlas never loses a gait: wherever ``find_gait`` (what ``tcaacg walk`` does) finds a
stable gait at a grid point, the atlas reports a stable gait of the same period and speed
there — on coarse 1-D lines (r0 at fixed trig across its period-doubling band, trig at fixed
r0, the simplest walker's slope through its cascade) and on a coarse 2-D grid."""

import numpy as np
import pytest

import tcaacg_jax as tc
from tcaacg_jax.analysis.atlas import atlas

LINES = {
    "r0 at trig -0.19": ({"r0": np.linspace(0.02, 0.14, 7)}, dict(k=100.0, trig=-0.19), "spring"),
    "trig at r0 0.11": ({"trig": np.linspace(-0.5, 0.1, 7)}, dict(k=100.0, r0=0.11), "spring"),
    "slope, simplest walker": ({"slope": np.linspace(0.009, 0.0185, 6)}, dict(b=1.0, l=1.0, g=1.0), "passive"),
    "(r0, trig) grid": (
        {"r0": np.array([0.03, 0.08, 0.13]), "trig": np.array([-0.45, -0.3, -0.15])},
        dict(k=100.0),
        "spring",
    ),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(LINES))
def test_atlas_has_every_stable_gait_find_gait_finds(name):
    axes, scalars, mode = LINES[name]
    names = list(axes)
    shape = tuple(len(v) for v in axes.values())
    centre = tuple(n // 2 for n in shape)
    points = {
        ij: tc.Params(mode=mode, **scalars, **{n: float(axes[n][i]) for n, i in zip(names, ij)})
        for ij in np.ndindex(shape)
    }
    seed = tc.find_gait(points[centre])
    assert seed.status == "ok"
    out = atlas(points[centre], axes, {centre: (np.asarray(seed.fixed_point), seed.period)}, chunk_size=8)
    assert np.all(out["status"] >= 0)
    checked = 0
    for ij, p in points.items():
        if out["searched"][ij] and out["status"][ij] != tc.Status.OK:
            continue  # find_gait itself ran here, inside the atlas, and found no gait
        gait = tc.find_gait(p)
        if gait.status != "ok" or not gait.max_abs_eig < 1:
            continue
        checked += 1
        assert out["status"][ij] == tc.Status.OK, (ij, tc.status_name(out["status"][ij]))
        assert out["max_abs_eig"][ij] < 1, ij
        assert out["period"][ij] == gait.period, (ij, out["period"][ij], gait.period)
        assert abs(out["speed"][ij] - gait.speed) <= 1e-6 * gait.speed, (ij, out["speed"][ij], gait.speed)
    assert checked >= 3
