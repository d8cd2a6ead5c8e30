"""The paper's sample gaits (``paper/samples.py``) on small synthetic atlases: ``paper_points``
(p1, p2, p3), ``p_star`` and ``fig3_samples`` (a)-(d) pick what a brute-force loop over every
grid point picks by the paper's definitions (README, "The paper's sample gaits"; the functions'
docstrings), ties, NaNs and atlases without the gait included.

Fast: no gait is computed. The datasets are written by ``atlas.to_dataset`` from hand-chosen
(and seeded random) speeds, mCoTs, statuses, eigenvalues and pushoff classes, and
``fig3_samples``'s dense strides are replaced by a table of what each grid point's stride says
(its status, and whether pushoff starts at the trigger instant)."""

import itertools
from types import SimpleNamespace

import numpy as np
import pytest

import tcaacg_jax as tc
import tcaacg_jax.hybrid.trajectory
from tcaacg_jax.analysis.atlas import OUTPUTS, to_dataset
from tcaacg_jax.model.status import PushoffClass, Status
from tcaacg_jax.paper.samples import fig3_samples, p_star, paper_points

NONE, TRIG, EXT = PushoffClass.NONE, PushoffClass.TRIG, PushoffClass.EXT
OK, FALL = Status.OK, Status.FALL_BACK
# The three basin variables of an atlas with basins (scaled lengths), written out here.
BASINS = ("basin_dtheta_s", "basin_theta_n", "basin_dtheta_n")
R0 = np.array([0.08, 0.095, 0.107, 0.118, 0.13])  # 0.107 is the grid's nearest r0 to 0.11
TRIG_GRID = np.array([-0.5, -0.4, -0.3, -0.2, -0.1, 0.0])


def atlas_dataset(status, eig, speed, mcot, klass, period=None, r0=R0, trig=TRIG_GRID, basins=None):
    """An atlas over (r0, trig) as ``to_dataset`` writes it; the fixed point of cell (i, j) is
    [i, j, 0] so that a fake stride can tell the cells apart."""
    shape = (len(r0), len(trig))
    result = {name: np.zeros(shape + ((3,) if name == "q" else ())) for name in OUTPUTS}
    result["q"][..., 0], result["q"][..., 1] = np.indices(shape)
    result.update(
        status=np.asarray(status, np.int32),
        max_abs_eig=np.asarray(eig, float),
        speed=np.asarray(speed, float),
        mcot=np.asarray(mcot, float),
        pushoff_class=np.asarray(klass, np.int32),
        period=np.ones(shape, np.int32) if period is None else np.asarray(period, np.int32),
    )
    ds = to_dataset(result, tc.Params(k=100.0), {"r0": r0, "trig": trig})
    for name, values in (basins or {}).items():
        ds[name] = (("r0", "trig"), np.asarray(values, float))
    return ds


def cells(ds):
    return list(itertools.product(range(ds.sizes["r0"]), range(ds.sizes["trig"])))


def stable_cells(ds):
    """Stable gaits by the paper's definition: the walk settles to a gait (status OK) whose
    largest Floquet multiplier modulus is below one (NaN is not below one)."""
    return [c for c in cells(ds) if ds["status"].values[c] == OK and ds["max_abs_eig"].values[c] < 1]


def point(ds, c):
    return (float(ds["r0"].values[c[0]]), float(ds["trig"].values[c[1]]))


def brute_points(ds):
    """p1, p2, p3 by a loop over the grid: ``{name: (best speed, [cells that reach it])}``."""
    stable = stable_cells(ds)
    r0 = ds["r0"].values
    candidates = {"p1": stable}
    distances = [abs(x - 0.11) for x in r0]
    nearest = min(range(len(r0)), key=lambda i: distances[i])
    candidates["p2"] = [c for c in stable if c[0] == nearest]
    post = [c for c in stable if ds["pushoff_class"].values[c] != EXT]
    if post:
        top = max(r0[c[0]] for c in post)
        candidates["p3"] = [c for c in post if r0[c[0]] == top]
    out = {}
    for name, group in candidates.items():
        if group:
            best = max(ds["speed"].values[c] for c in group)
            out[name] = (best, [c for c in group if ds["speed"].values[c] == best])
    return out


def assert_points_match_brute_force(ds):
    got, want = paper_points(ds), brute_points(ds)
    assert set(got) == set(want)
    for name, (best, ties) in want.items():
        r0, trig, speed, mcot = got[name]
        assert speed == best, name
        assert any((r0, trig) == point(ds, c) and mcot == ds["mcot"].values[c] for c in ties), (name, got[name], ties)
    return got


# A hand-made 5 x 6 atlas. Rows r0, columns trig; F = a fall (NaN numbers), U = unstable.
NAN = np.nan
STATUS = np.array(
    [
        [OK, OK, OK, OK, FALL, FALL],
        [OK, OK, OK, OK, OK, FALL],
        [OK, OK, OK, OK, OK, OK],
        [FALL, OK, OK, OK, OK, OK],
        [FALL, FALL, OK, OK, OK, FALL],
    ]
)
EIG = np.array(
    [
        [0.5, 0.6, 0.7, 0.8, NAN, NAN],
        [0.4, 0.5, 0.9, 0.99, 1.2, NAN],
        [0.3, 0.5, 0.6, 0.7, 1.0, NAN],  # eig exactly 1: not stable; NaN with status OK: not stable
        [NAN, 0.8, 0.7, 0.6, 0.5, 0.95],
        [NAN, NAN, 1.5, 0.9, 0.2, NAN],
    ]
)
SPEED = np.array(
    [
        [0.70, 0.75, 0.80, 0.78, NAN, NAN],
        [0.80, 0.85, 0.95, 0.90, 1.40, NAN],  # 1.40: the fastest walk, but unstable
        [0.85, 0.90, 1.05, 1.00, 1.30, 1.35],  # p2's row: 1.30 (eig 1), 1.35 (eig NaN) not stable
        [NAN, 0.95, 1.10, 1.15, 1.00, 0.90],
        [NAN, NAN, 1.50, 1.21, 1.05, NAN],  # 1.50 unstable; p1 = 1.21
    ]
)
MCOT = 0.05 + 0.05 * np.nan_to_num(SPEED, nan=0.0) ** 2
KLASS = np.array(
    [
        [NONE, NONE, TRIG, TRIG, NONE, NONE],
        [NONE, TRIG, TRIG, EXT, EXT, NONE],
        [TRIG, TRIG, EXT, EXT, EXT, EXT],
        [NONE, TRIG, TRIG, EXT, EXT, EXT],  # post-collision at r0 0.118: trig -0.4, -0.3 (1.10)
        [NONE, NONE, TRIG, EXT, EXT, NONE],  # r0 0.13: post-collision only at trig -0.3, unstable
    ]
)


def test_paper_points_pick_the_brute_force_gaits_of_a_hand_made_atlas():
    ds = atlas_dataset(STATUS, EIG, SPEED, MCOT, KLASS)
    got = assert_points_match_brute_force(ds)
    # The same, read off the tables above by hand.
    assert got["p1"][:3] == (0.13, -0.2, 1.21)
    assert got["p2"][:3] == (0.107, -0.3, 1.05)
    assert got["p3"][:3] == (0.118, -0.3, 1.10)
    assert got["p1"][3] == pytest.approx(0.05 + 0.05 * 1.21**2)


def test_paper_points_with_ties_nans_and_missing_gaits():
    # No stable gait anywhere: nothing.
    assert paper_points(atlas_dataset(STATUS, EIG + 2, SPEED, MCOT, KLASS)) == {}
    # Every stable gait pushes off in single support: no p3.
    got = paper_points(atlas_dataset(STATUS, EIG, SPEED, MCOT, np.full_like(KLASS, EXT)))
    assert set(got) == {"p1", "p2"}
    # No stable gait in the row nearest r0 = 0.11: no p2 (not the fastest of another row).
    eig = EIG.copy()
    eig[2] = 1.5
    got = assert_points_match_brute_force(atlas_dataset(STATUS, eig, SPEED, MCOT, KLASS))
    assert "p2" not in got and set(got) == {"p1", "p3"}
    # A tie for the fastest: either of the tied gaits, with its own mCoT.
    speed, mcot = SPEED.copy(), MCOT.copy()
    speed[3, 3], mcot[3, 3] = 1.21, 0.2
    got = assert_points_match_brute_force(atlas_dataset(STATUS, EIG, speed, mcot, KLASS))
    assert got["p1"][2] == 1.21


def test_paper_points_agree_with_brute_force_on_random_atlases():
    rng = np.random.default_rng(16)
    for _ in range(200):
        shape = (int(rng.integers(1, 6)), int(rng.integers(1, 6)))
        r0 = np.sort(rng.choice(np.round(np.linspace(0.06, 0.15, 31), 6), shape[0], replace=False))
        trig = np.sort(rng.choice(np.round(np.linspace(-0.6, 0.3, 31), 6), shape[1], replace=False))
        status = np.where(rng.random(shape) < 0.7, OK, rng.integers(1, 9, shape))
        eig = rng.choice([0.2, 0.6, 0.99, 1.0, 1.3, NAN], shape)
        speed = rng.choice([0.8, 0.9, 1.0, 1.1], shape)  # few values: many ties
        speed = np.where(status == OK, speed, NAN)
        mcot = np.where(status == OK, rng.random(shape), NAN)
        ds = atlas_dataset(status, eig, speed, mcot, rng.integers(0, 3, shape), r0=r0, trig=trig)
        assert_points_match_brute_force(ds)


# --- p* ----------------------------------------------------------------------------------


def brute_p_star(ds, speed=1.0, mcot=0.08, window=(0.05, 0.01)):
    """The stable gait with the widest basin (sum of the three scaled lengths, all known) among
    those within the window around (V, mCoT): ``(best sum, [cells that reach it])`` or None."""
    best, ties = -np.inf, []
    for c in stable_cells(ds):
        v, m = ds["speed"].values[c], ds["mcot"].values[c]
        if not (abs(v - speed) <= window[0] and abs(m - mcot) <= window[1]):
            continue
        lengths = [ds[name].values[c] for name in BASINS]
        if not all(np.isfinite(lengths)):
            continue
        total = sum(lengths)
        if total > best:
            best, ties = total, [c]
        elif total == best:
            ties.append(c)
    return None if not ties else (best, ties)


def assert_p_star_matches_brute_force(ds, **kwargs):
    got, want = p_star(ds, **kwargs), brute_p_star(ds, **kwargs)
    if want is None:
        assert got is None
        return got
    best, ties = want
    r0, trig, speed, mcot, total = got
    assert total == pytest.approx(best, rel=1e-12)
    c = next(c for c in ties if (r0, trig) == point(ds, c))  # one of the widest
    assert (speed, mcot) == (ds["speed"].values[c], ds["mcot"].values[c])
    return got


def basin_tables(shape, rng):
    return {name: rng.choice([0.05, 0.1, 0.2, 0.4, NAN], shape) for name in BASINS}


def test_p_star_is_the_widest_basin_near_one_metre_per_second_and_mcot_0_08():
    speed = np.full(STATUS.shape, 1.0)
    mcot = np.full(STATUS.shape, 0.08)
    basins = {name: np.full(STATUS.shape, 0.1) for name in BASINS}
    # (0, 0): the widest basin (sum 0.9) but V = 1.06, outside the window; (0, 1) sum 0.8 but
    # mCoT 0.0905 outside; (1, 1) sum 0.7 but unstable; (1, 0) sum 0.65 with one basin NaN.
    speed[0, 0], mcot[0, 1] = 1.06, 0.0905
    for c, total in (((0, 0), 0.9), ((0, 1), 0.8), ((1, 1), 0.7)):
        basins["basin_dtheta_s"][c] = total - 0.2
    basins["basin_theta_n"][1, 0], basins["basin_dtheta_s"][1, 0] = NAN, 0.45
    # (3, 2): the widest in the window, sum 0.6, at V 0.951 and mCoT 0.0701 (just inside).
    speed[3, 2], mcot[3, 2], basins["basin_dtheta_n"][3, 2] = 0.951, 0.0701, 0.4
    eig = EIG.copy()
    eig[1, 1] = 1.01
    ds = atlas_dataset(STATUS, eig, speed, mcot, KLASS, basins=basins)
    got = assert_p_star_matches_brute_force(ds)
    assert got[:4] == (0.118, -0.3, 0.951, 0.0701) and got[4] == pytest.approx(0.6)
    # Nothing in the window (or no basins anywhere): None.
    assert p_star(atlas_dataset(STATUS, EIG, speed + 0.2, mcot, KLASS, basins=basins)) is None
    nan_basins = {name: np.full(STATUS.shape, NAN) for name in BASINS}
    assert p_star(atlas_dataset(STATUS, EIG, speed, mcot, KLASS, basins=nan_basins)) is None
    # Another window moves the choice.
    assert_p_star_matches_brute_force(ds, speed=1.06, mcot=0.08, window=(0.005, 0.001))
    assert p_star(ds, speed=1.06, mcot=0.08, window=(0.005, 0.001))[:2] == (0.08, -0.5)


def test_p_star_agrees_with_brute_force_on_random_atlases():
    rng = np.random.default_rng(5)
    for _ in range(200):
        shape = (int(rng.integers(1, 6)), int(rng.integers(1, 6)))
        status = np.where(rng.random(shape) < 0.8, OK, FALL)
        eig = rng.choice([0.5, 0.99, 1.0, NAN], shape)
        speed = rng.choice([0.9, 0.96, 1.0, 1.04, 1.1], shape)
        mcot = rng.choice([0.065, 0.075, 0.08, 0.085, 0.095], shape)
        ds = atlas_dataset(
            status,
            eig,
            speed,
            mcot,
            np.zeros(shape),
            r0=R0[: shape[0]],
            trig=TRIG_GRID[: shape[1]],
            basins=basin_tables(shape, rng),
        )
        assert_p_star_matches_brute_force(ds)


# --- fig3_samples --------------------------------------------------------------------------


@pytest.fixture
def strides(monkeypatch):
    """Replace the dense stride by a table: ``strides[(i, j)] = (status, pushoff - trigger
    time)``; a cell not in it walks with pushoff at the trigger. Records the cells asked for."""
    table, asked = {}, []

    def fake_stride(q, params, *args, **kwargs):
        cell = (int(q[0]), int(q[1]))
        assert (float(params.r0), float(params.trig)) == pytest.approx((R0[cell[0]], TRIG_GRID[cell[1]]))
        asked.append(cell)
        status, lag = table.get(cell, (OK, 0.0))
        return SimpleNamespace(status=status, trigger_time=0.2, pushoff_time=0.2 + lag)

    monkeypatch.setattr(tcaacg_jax.hybrid.trajectory, "stride", fake_stride)
    return SimpleNamespace(table=table, asked=asked)


def brute_fig3(ds, table):
    """The sample gaits by their definitions, by a loop: among stable period-1 gaits, (b) the
    R2-only gait (class TRIG) and (d) the R1 gait (class NONE) nearest the middle of their
    region, (a) and (c) the R3 gaits (class EXT) nearest the middle of R3 whose stride starts
    pushoff after the trigger (a) or at it (c, within 1e-6 s); only gaits whose stride walks.
    The middle is the median grid index of the region. Returns ``{label: [cells as near]}``."""
    stable = [c for c in stable_cells(ds) if ds["period"].values[c] == 1]
    out = {}
    for kinds, klass in (("b", TRIG), ("d", NONE), ("ac", EXT)):
        region = [c for c in stable if ds["pushoff_class"].values[c] == klass]
        if not region:
            continue
        middle = np.median(np.array(region), axis=0)
        for label in kinds:
            good = []
            for c in region:
                status, lag = table.get(c, (OK, 0.0))
                if status == OK and (label in "bd" or (label == "c") == (abs(lag) <= 1e-6)):
                    good.append((float(np.sum((np.array(c) - middle) ** 2)), c))
            if good:
                nearest = min(d for d, _ in good)
                out[label] = [c for d, c in good if d == nearest]
    return out


def assert_fig3_matches_brute_force(ds, strides, tries=12):
    got = fig3_samples(ds, tries=tries)
    want = brute_fig3(ds, strides.table)
    assert [label for label, *_ in got] == sorted(want)
    for label, x, y, s in got:
        assert s.status == OK
        assert any((x, y) == pytest.approx(point(ds, c), abs=1e-12) for c in want[label]), (label, x, y, want[label])
    return {label: (x, y) for label, x, y, _ in got}


def test_fig3_samples_pick_the_brute_force_gaits_of_a_hand_made_atlas(strides):
    period = np.ones(STATUS.shape, int)
    period[2, 1] = 2  # a stable period-2 gait of class TRIG: not a sample
    ds = atlas_dataset(STATUS, EIG, SPEED, MCOT, KLASS, period=period)
    # R3's stable period-1 gaits: (1, 3), (2, 2), (2, 3), (3, 3), (3, 4), (3, 5), (4, 3), (4, 4);
    # the middle (median index) is (3, 3). Pushoff after the trigger at (2, 3) and (3, 4) (a),
    # at it, to 5e-7 s, at (3, 3) (c); (3, 4), as near as (2, 3), has a stride that falls.
    strides.table.update({(2, 3): (OK, 0.01), (3, 4): (FALL, 0.01), (3, 3): (OK, 5e-7)})
    # R2's stable period-1 gaits: (0, 2), (0, 3), (1, 1), (1, 2), (2, 0), (3, 1), (3, 2);
    # the middle (1, 2) falls; (0, 2) and (1, 1) are next, at distance 1. R1's: (0, 0), (0, 1),
    # (1, 0), the middle (0, 0).
    strides.table[(1, 2)] = (FALL, 0.0)
    got = assert_fig3_matches_brute_force(ds, strides)
    assert got["a"] == (0.107, -0.2) and got["c"] == (0.118, -0.2)
    assert got["b"] in ((0.08, -0.3), (0.095, -0.4))
    assert got["d"] == (0.08, -0.5)
    # The strides asked for are of stable period-1 gaits only.
    stable = set(stable_cells(ds)) - {(2, 1)}
    assert strides.asked and set(strides.asked) <= stable


def test_fig3_samples_leave_out_the_kinds_the_atlas_lacks(strides):
    ds = atlas_dataset(STATUS, EIG, SPEED, MCOT, np.full_like(KLASS, TRIG))
    assert list(assert_fig3_matches_brute_force(ds, strides)) == ["b"]
    # No stable gait: no sample, and no stride computed.
    strides.asked.clear()
    assert fig3_samples(atlas_dataset(STATUS, EIG + 2, SPEED, MCOT, KLASS)) == []
    assert strides.asked == []
    # Every R3 stride starts pushoff after the trigger: (a) but no (c); every stride falls: none.
    ds = atlas_dataset(STATUS, EIG, SPEED, MCOT, KLASS)
    strides.table.update({c: (OK, 0.01) for c in cells(ds)})
    assert {"a", "b", "d"} == set(assert_fig3_matches_brute_force(ds, strides))
    strides.table.update({c: (FALL, 0.01) for c in cells(ds)})
    assert fig3_samples(ds) == []


def test_fig3_samples_agree_with_brute_force_on_random_atlases(strides):
    rng = np.random.default_rng(3)
    for _ in range(150):
        shape = (int(rng.integers(1, 6)), int(rng.integers(1, 7)))
        status = np.where(rng.random(shape) < 0.8, OK, FALL)
        eig = rng.choice([0.5, 0.99, 1.0, NAN], shape)
        period = rng.choice([1, 1, 1, 2], shape)
        ds = atlas_dataset(
            status,
            eig,
            np.ones(shape),
            np.ones(shape),
            rng.integers(0, 3, shape),
            period=period,
            r0=R0[: shape[0]],
            trig=TRIG_GRID[: shape[1]],
        )
        strides.table.clear()
        for c in cells(ds):
            strides.table[c] = (OK if rng.random() < 0.7 else FALL, rng.choice([0.0, 3e-7, 1e-3]))
        # Enough tries for every gait of a region: the definitions ask for the nearest of all.
        assert_fig3_matches_brute_force(ds, strides, tries=ds.sizes["r0"] * ds.sizes["trig"])
