"""Gait metrics against a direct computation from the stride, Pareto fronts, and the impulsive
pushoff's energy balance over a 1-D atlas."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tcaacg_jax as tc
from tcaacg_jax.analysis.atlas import FIELDS, atlas, solve_chunk, to_dataset
from tcaacg_jax.analysis.pareto import compare_fronts, pareto_front, stable_gaits


def _dominated(speed, mcot, i):
    better = (speed >= speed[i]) & (mcot <= mcot[i]) & ((speed > speed[i]) | (mcot < mcot[i]))
    return bool(np.any(better))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 12), st.integers(0, 12)), min_size=1, max_size=40))
def test_pareto_front_is_exactly_the_undominated_points(points):
    # Small integers make ties (equal speed or cost, and equal points) common.
    speed, mcot = (np.array(c, np.float64) for c in zip(*points))
    front = set(pareto_front(speed, mcot).tolist())
    assert front == {i for i in range(len(speed)) if not _dominated(speed, mcot, i)}


def test_pareto_front_ignores_nan_and_is_sorted_by_cost():
    speed = np.array([1.0, 0.9, np.nan, 1.2, 1.1])
    mcot = np.array([0.07, 0.05, 0.01, 0.09, 0.10])
    front = pareto_front(speed, mcot)
    assert front.tolist() == [1, 0, 3]  # 4 is slower and costlier than 3; 2 is NaN
    with pytest.raises(ValueError, match="speed and mcot"):
        pareto_front(speed, mcot[:3])


def test_compare_fronts_reads_cheaper_and_faster_fractions():
    a = {"speed": np.array([0.8, 1.0, 1.2]), "mcot": np.array([0.04, 0.05, 0.07])}
    b = {"speed": np.array([0.8, 1.0, 1.2]), "mcot": np.array([0.05, 0.06, 0.08])}
    out = compare_fronts(a, b, n=11)
    assert out["cheaper_fraction"] == 1.0 and compare_fronts(b, a, n=11)["cheaper_fraction"] == 0.0
    assert out["faster_fraction"] > 0.5


@pytest.fixture(scope="module")
def p2_attractor(p2, p2_gait):
    fields = {f: np.array([float(getattr(p2, f))]) for f in FIELDS}
    return solve_chunk("track", np.asarray(p2_gait.q)[None], np.array([1]), fields, fields, "spring", 120)


def test_speed_and_mcot_of_a_period_one_gait_match_its_stride(p2, p2_attractor):
    """V = (hip advance over the stride) / (liftoff-to-liftoff time) and mCoT = 1/2 k r0^2 /
    (m_b g d), with the hip's position from the dense stride (stance toe at the origin through
    the step, the rear toe in double support), against the atlas's metrics."""
    out = {k: v[0] for k, v in p2_attractor.items()}
    assert out["status"] == tc.Status.OK and out["period"] == 1
    s = tc.stride(out["q"], p2)
    l, k, r0, m_b, g = (float(getattr(p2, f)) for f in ("l", "k", "r0", "m_b", "g"))
    hip_x = (l + s.r) * np.sin(s.theta_s)
    advance = hip_x[-1] - hip_x[0]
    assert out["speed"] == pytest.approx(advance / s.liftoff_time, rel=1e-7)
    assert out["step_time"] == pytest.approx(s.liftoff_time, rel=1e-9)
    assert out["step_length"] == pytest.approx(advance, rel=1e-7)
    energy = 0.5 * k * r0**2
    assert out["energy_in"] == pytest.approx(energy, rel=1e-12)
    assert out["mcot"] == pytest.approx(energy / (m_b * g * advance), rel=1e-7)
    # Level ground, periodic gait: what the spring puts in, the heel strike takes out.
    assert out["impact_loss"] == pytest.approx(energy, rel=1e-6)


@pytest.fixture(scope="module")
def impulsive_atlas():
    """A 1-D atlas over the impulsive pushoff's energy E per step, seeded at E = 0.605 J."""
    base = tc.Params(mode="impulsive", energy=0.605)
    fp = tc.fixed_point(np.array([1.88, 0.529, 0.923]), base)
    axes = {"energy": np.array([0.5, 0.55, 0.605, 0.65, 0.7])}
    return base, to_dataset(atlas(base, axes, {(2,): np.asarray(fp.q)}, chunk_size=8), base, axes)


@pytest.mark.slow
def test_impulsive_atlas_gaits_balance_energy_and_form_a_front(impulsive_atlas):
    """Each period-1 gait of the impulsive atlas loses E at heel strike (level ground), its
    mCoT is E / (m_b g d), and faster gaits cost more."""
    base, ds = impulsive_atlas
    ok = (ds["status"].values == tc.Status.OK) & (ds["period"].values == 1)
    assert ds["status"].dims == ("energy",) and ok.sum() >= 4
    energy = ds["energy"].values[ok]
    np.testing.assert_allclose(ds["impact_loss"].values[ok], energy, rtol=1e-7)
    np.testing.assert_allclose(ds["energy_in"].values[ok], energy, rtol=1e-12)
    weight = float(base.m_b) * float(base.g)
    np.testing.assert_allclose(ds["mcot"].values[ok], energy / (weight * ds["step_length"].values[ok]), rtol=1e-10)
    gaits = stable_gaits(ds)
    front = pareto_front(gaits["speed"], gaits["mcot"])
    assert len(front) == len(gaits["speed"])  # more energy: faster and costlier, all undominated


@pytest.mark.slow
def test_make_figures_writes_every_figure_and_reuses_saved_atlases(tmp_path, impulsive_atlas):
    import json

    from tcaacg_jax.paper.figures import make_figures

    tiny = {
        "k100": {"r0": (0.105, 0.115, 3), "trig": (-0.27, -0.23, 3)},
        "k300": {"r0": (0.035, 0.045, 3), "trig": (-0.27, -0.23, 3)},
        "impulsive": {"energy": (0.55, 0.65, 3)},
        "basin_stride": 1,
        "slice_n": 3,
    }
    impulsive_atlas[1].to_netcdf(tmp_path / "saved_impulsive.nc")  # a saved atlas, given
    lines = []
    numbers = make_figures(tmp_path, tiny, {"impulsive": tmp_path / "saved_impulsive.nc"}, log=lines.append)
    for name in ("fig3_k100", "fig4_speed", "fig4_mcot", "fig5_basins", "fig6_fronts"):
        for ext in ("png", "pdf"):
            assert (tmp_path / f"{name}.{ext}").stat().st_size > 5_000
    assert (tmp_path / "fig5_slice_pstar.png").exists() == (numbers["p_star"] is not None)
    assert json.loads((tmp_path / "numbers.json").read_text()) == json.loads(json.dumps(numbers))
    assert numbers["stable_gaits"]["k100"] >= 6 and numbers["stable_gaits"]["impulsive"] >= 4
    assert "p2" in numbers["points"]
    # The README's Fig. 6 table, by brute force over each model's stable gaits.
    import xarray as xr

    table = numbers["cheapest_mcot_at_speed"]
    assert list(table) == ["0.6", "0.8", "0.9", "1", "1.05"]
    for name, saved in (("k100", "atlas_k100.nc"), ("k300", "atlas_k300.nc"), ("impulsive", "saved_impulsive.nc")):
        with xr.open_dataset(tmp_path / saved) as ds:
            g = stable_gaits(ds)
        for v, row in table.items():
            fast = [m for speed, m in zip(g["speed"], g["mcot"]) if speed >= float(v)]
            assert row[name] == (min(fast) if fast else None), (name, v)
    assert set(numbers["k300_vs_k100"]) >= {"cheaper_fraction", "faster_fraction", "claim"}
    # The atlas's breakdown and the basin lengths the README quotes, counted from the saved files.
    with xr.open_dataset(tmp_path / "atlas_k100.nc") as ds:
        status = ds["status"].values
    counts = numbers["breakdown"]["k100"]
    assert counts["points"] == 9 and counts["walk"] == int(np.sum(status == 0))
    assert counts["walk"] + sum(counts["failures"].values()) == 9
    at = numbers["points"]["p2"]
    with xr.open_dataset(tmp_path / "atlas_basins_k100.nc") as ds:
        lengths = ds["basin_dtheta_s"].values
        i, j = (
            int(np.argmin(np.abs(ds["r0"].values - at["r0"]))),
            int(np.argmin(np.abs(ds["trig"].values - at["trig"]))),
        )
    assert numbers["basins"]["largest"][0] == np.nanmax(lengths)
    assert numbers["basins"]["median"][0] == np.nanmedian(lengths)
    p2 = numbers["basins"]["at"]["p2"]
    assert p2 is None if np.isnan(lengths[i, j]) else p2[0] == lengths[i, j]
    lines.clear()
    make_figures(tmp_path, tiny, {"impulsive": tmp_path / "saved_impulsive.nc"}, log=lines.append)
    assert sum("reusing" in line for line in lines) == 4 and not any("computing" in line for line in lines)


@pytest.mark.slow
def test_stiffer_spring_at_fixed_energy_moves_the_gait_towards_the_impulsive_one():
    """E = 1/2 k r0^2 = 0.3 J per step, trig = -0.25 rad, k from 130 to 300 N/m: the gait
    (followed by continuation in k) comes closer to the impulsive pushoff's gait of the same E
    in state and speed at every step up in k. (At this trig no gait is left above k ~ 400
    N/m: a stiffer spring is spent before heel strike, a ``flight`` failure.)"""
    energy = 0.3
    impulsive = tc.fixed_point(np.array([1.61, 0.448, 1.006]), tc.Params(mode="impulsive", energy=energy))
    assert bool(impulsive.converged) and float(impulsive.max_abs_eig) < 1
    _, info = tc.poincare_map(impulsive.q, tc.Params(mode="impulsive", energy=energy))
    v_impulsive = float(info.speed)
    q, distance, speed_gap = np.array([0.966, 0.435, 0.699]), [], []
    for k in (130.0, 170.0, 220.0, 300.0):
        p = tc.Params(k=k, r0=float(np.sqrt(2 * energy / k)), trig=-0.25)
        fp = tc.fixed_point(q, p)
        assert bool(fp.converged) and float(fp.max_abs_eig) < 1, k
        q = np.asarray(fp.q)
        _, info = tc.poincare_map(fp.q, p)
        distance.append(np.max(np.abs(q - np.asarray(impulsive.q))))
        speed_gap.append(v_impulsive - float(info.speed))
    assert np.all(np.diff(distance) < 0) and np.all(np.diff(speed_gap) < 0) and speed_gap[-1] > 0
