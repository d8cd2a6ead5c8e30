"""Basins of attraction (``basins.py``, paper Fig. 5) on the p2 gait and a second gait: the
unperturbed start returns, a large theta_s' decrease falls, the measure converges as the grid
is refined, a batch equals its points one by one, a slice agrees with the 1-D basins through
its centre, and the atlas gains the three variables (NaN without a stable gait).

Compile time dominates: everything runs with the default solver, ``n_steps`` and ``tol``, so
one single-point program (n = N) and one pair of block programs (orbits, walks; any n) serve
the whole module (about 40 s on 2 cores)."""

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import P2
from hypothesis import given, settings
from hypothesis import strategies as st

import tcaacg_jax as tc
from tcaacg_jax.analysis.atlas import OUTPUTS, to_dataset
from tcaacg_jax.analysis.basins import (
    NOT_BACK,
    RETURNED,
    VARIABLES,
    atlas_basins,
    basin_lengths,
    basin_slice,
    basins_batch,
    perturbations,
)
from tcaacg_jax.plots.basins import plot_basin_slice, plot_basins

N = 11
WIDE = (0.5, 0.025, 8.0)  # theta_s' over +-0.5 rad/s: -0.5 stops the stance leg before the apex
P50 = dict(k=100.0, r0=0.05, trig=-0.3)
P50_START = np.array([0.69651426, 0.35625842, 0.57065757])  # its gait in the k = 100 atlas
# The paper's scaling of the basin lengths of [theta_s', theta_n, theta_n'], copied from its text
# ("normalized by multiplying them with [5.75, 7.35, 0.195], respectively"), not from the package.
PAPER_SCALE = np.array([5.75, 7.35, 0.195])


@pytest.fixture(scope="module")
def p50_gait():
    fp = tc.fixed_point(jnp.asarray(P50_START), tc.Params(**P50))
    assert bool(fp.converged) and float(fp.max_abs_eig) < 1
    return fp


@pytest.fixture(scope="module")
def p2_basin(p2, p2_gait):
    return basin_lengths(p2_gait.q, 1, p2, WIDE, N)


def test_perturbation_grid_holds_zero_and_checks_n():
    deltas = perturbations(WIDE, N)
    assert deltas.shape == (3, N) and np.all(deltas[:, N // 2] == 0.0)
    np.testing.assert_allclose(deltas[:, [0, -1]], np.array(WIDE)[:, None] * [-1, 1])
    with pytest.raises(ValueError, match="odd"):
        perturbations(WIDE, 10)


def test_zero_perturbation_returns_and_a_large_slowdown_falls(p2_basin):
    codes = np.asarray(p2_basin.codes)
    assert codes.shape == (3, N)
    assert np.all(codes[:, N // 2] == RETURNED)  # delta = 0 is inside along every coordinate
    assert codes[0, 0] == tc.Status.FALL_BACK  # theta_s' - 0.5 rad/s: the stance leg falls back
    assert np.all(codes[:, [0, -1]] > 0)  # the grid's ends are outside, with their failure codes
    spacing = np.diff(np.asarray(p2_basin.deltas), axis=1)[:, 0]
    np.testing.assert_allclose(p2_basin.lengths, np.sum(codes == RETURNED, axis=1) * spacing)
    np.testing.assert_allclose(p2_basin.scaled, np.asarray(p2_basin.lengths) * PAPER_SCALE, rtol=1e-15)
    assert np.all(np.asarray(p2_basin.steps)[codes == RETURNED] >= 1)


def test_measure_converges_as_the_grid_is_refined(p2, p2_gait):
    # Half-widths that hold p2's basin closely, so that the coarse grid resolves it.
    half_width = (0.06, 0.012, 4.0)
    batch = tc.Params(**{**P2, "k": np.array([P2["k"]])})
    lengths = {n: basins_batch(np.asarray(p2_gait.q)[None], [1], batch, half_width, n).lengths[0] for n in (13, 25, 49)}
    for coarse, fine in ((13, 25), (25, 49)):
        spacing = np.asarray(half_width) / (coarse // 2)
        assert np.all(np.abs(lengths[fine] - lengths[coarse]) <= 1.01 * spacing), (coarse, lengths)
    assert np.all(lengths[49] > 0)


def test_batch_equals_its_points_one_by_one(p2, p2_gait, p50_gait, p2_basin):
    qs = np.stack([np.asarray(p50_gait.q), np.asarray(p2_gait.q), np.asarray(p50_gait.q)])
    batch = tc.Params(k=100.0 * np.ones(3), r0=np.array([0.05, 0.11, 0.05]), trig=np.array([-0.3, -0.25, -0.3]))
    basins = basins_batch(qs, [1, 1, 1], batch, WIDE, N, block=16)  # blocks straddle the points
    single = basin_lengths(p50_gait.q, 1, tc.Params(**P50), WIDE, N)
    for k, one in ((0, single), (1, p2_basin), (2, single)):
        np.testing.assert_array_equal(basins.codes[k], np.asarray(one.codes))
        np.testing.assert_array_equal(basins.steps[k], np.asarray(one.steps))
        np.testing.assert_allclose(basins.scaled[k], np.asarray(one.scaled))


def test_slice_through_the_gait_agrees_with_the_one_dimensional_basins(p2, p2_gait, p2_basin, tmp_path):
    codes, (x, y) = basin_slice(p2_gait.q, 1, p2, coords=(0, 2), n=(N, N), half_width=WIDE)
    assert codes.shape == (N, N) and codes[N // 2, N // 2] == RETURNED
    np.testing.assert_array_equal(codes[:, N // 2], np.asarray(p2_basin.codes)[0])
    np.testing.assert_array_equal(codes[N // 2, :], np.asarray(p2_basin.codes)[2])
    np.testing.assert_allclose(x, float(p2_gait.q[0]) + perturbations(WIDE, N)[0])
    assert set(np.unique(codes)) <= {NOT_BACK, RETURNED} | {int(s) for s in tc.Status}
    plot_basin_slice(codes, (x, y), (0, 2), path=tmp_path / "slice.png")
    assert (tmp_path / "slice.png").stat().st_size > 0


def test_atlas_gains_the_basin_variables_nan_without_a_stable_gait(p2_gait, p50_gait, p2_basin, tmp_path):
    # A 2 x 2 atlas over (r0, trig): two stable gaits, a fall and an unstable gait.
    axes = {"r0": np.array([0.05, 0.11]), "trig": np.array([-0.3, -0.25])}
    result = {name: np.zeros((2, 2) + ((3,) if name == "q" else ())) for name in OUTPUTS}
    result["q"][0, 0], result["q"][1, 1] = np.asarray(p50_gait.q), np.asarray(p2_gait.q)
    result["q"][1, 0] = np.asarray(p2_gait.q)
    result["status"] = np.array([[0, tc.Status.FALL_BACK], [0, 0]])
    result["period"] = np.array([[1, 0], [1, 1]])
    result["max_abs_eig"] = np.array([[0.5, np.inf], [1.5, 0.7]])
    result["attempts"] = np.ones((2, 2), int)
    ds = to_dataset(result, tc.Params(**P2), axes)
    out = atlas_basins(ds, stride=1, n=N, half_width=WIDE)
    for c, name in enumerate(VARIABLES):
        assert out[name].dims == ("r0", "trig") and out[name].attrs["scale"] == PAPER_SCALE[c]
        assert np.isnan(out[name].values[0, 1]) and np.isnan(out[name].values[1, 0])  # fall, unstable
        assert out[name].values[1, 1] == pytest.approx(float(p2_basin.scaled[c]))
        assert out[name].values[0, 0] > 0
    assert "basin_theta_n" not in ds  # a copy: the input is unchanged
    strided = atlas_basins(ds, stride=(1, 2), n=N, half_width=WIDE)  # trig index 0 only
    assert np.isnan(strided["basin_dtheta_s"].values[1, 1])
    assert strided["basin_dtheta_s"].values[0, 0] == out["basin_dtheta_s"].values[0, 0]
    plot_basins(out, points={"p2": (0.11, -0.25), "p50": (0, 0)}, path=tmp_path / "fig5.png")
    assert (tmp_path / "fig5.png").stat().st_size > 0


@settings(max_examples=8, deadline=None)
@given(
    widths=st.tuples(st.floats(1e-4, 3.0), st.floats(1e-5, 0.3), st.floats(1e-3, 30.0)),
    shift=st.tuples(st.floats(-0.05, 0.05), st.floats(-0.01, 0.01), st.floats(-0.5, 0.5)),
)
def test_basins_of_random_widths_and_centres_are_finite_lengths_with_codes(p2, p2_gait, widths, shift):
    """The module's single-point program (n = N) over random half widths (up to ones where most
    starts fail or leave the section) and centres off the gait: every outcome is RETURNED,
    NOT_BACK or a Status code, every length is finite and between 0 and the grid's span plus one
    spacing, and it is the spacing times the number of starts that returned."""
    basin = basin_lengths(p2_gait.q + jnp.asarray(shift), 1, p2, widths, N)
    codes, lengths = np.asarray(basin.codes), np.asarray(basin.lengths)
    assert np.all((codes == RETURNED) | (codes == NOT_BACK) | ((codes > 0) & (codes < len(tc.STATUS_NAMES))))
    spacing = 2 * np.asarray(widths) / (N - 1)
    assert np.all(np.isfinite(lengths)) and np.all(lengths >= 0) and np.all(lengths <= 2 * np.asarray(widths) + spacing)
    np.testing.assert_allclose(lengths, spacing * np.sum(codes == RETURNED, axis=1), rtol=1e-12)
