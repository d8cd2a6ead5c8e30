"""The atlas's host side at scale, its chunks answered by a rule (``atlas_standin.py``) so that
grids of 10^4 points run in seconds: with a store the result grids live in memory-mapped files,
not in the process's memory (and in memory, said once, where they cannot be mapped); a wave
holds at most ``IN_FLIGHT`` chunks; the nearest solved point of a bridging wave is the first
nearest, as a brute-force search finds it."""

import tracemalloc

import numpy as np
import pytest
from atlas_standin import StandIn
from hypothesis import given, settings
from hypothesis import strategies as st

import tcaacg_jax as tc
from tcaacg_jax.analysis import atlas as atlas_module
from tcaacg_jax.analysis.atlas import _nearest, atlas

N = 120  # a 120 x 120 grid: 14,400 points, the paper grid's size
AXES = {"r0": np.linspace(0.0, 0.16, N), "trig": np.linspace(-0.35, -0.15, N)}
SEED = {(80, 60): np.zeros(3)}


def traced_growth(**kwargs):
    """(the result on a 120 x 120 grid, how many bytes a point the peak of Python's traced
    allocations during the atlas grows by from a 60 x 60 grid to it): what the host holds for
    the grid, without what it holds for any sweep (imports, the store's key). At most 4 chunks
    of 64 points are in flight, and every point is inside the rule's ellipse, so the waves reach
    all of them and no bridging wave holds most of the grid."""
    import scipy.spatial  # noqa: F401 (the bridging wave's; imported once, outside the measure)

    peaks = []
    for n in (60, 60, 120):  # the first run imports what sweeps import once
        inside = {"r0": np.linspace(0.04, 0.12, n), "trig": np.linspace(-0.3, -0.2, n)}
        tracemalloc.start()
        try:
            out = atlas(
                tc.Params(),
                inside,
                {(n // 2, n // 3): np.zeros(3)},
                chunk_size=64,
                executor=StandIn(band=False),
                search=False,
                **kwargs,
            )
            peaks.append(tracemalloc.get_traced_memory()[1])
        finally:
            tracemalloc.stop()
    return out, (peaks[2] - peaks[1]) / (120**2 - 60**2)


def test_with_a_store_the_result_grids_are_files_not_process_memory(tmp_path, monkeypatch):
    monkeypatch.setattr(atlas_module, "IN_FLIGHT", 4)
    in_memory, held = traced_growth()
    streamed, held_with_store = traced_growth(store=tmp_path)
    assert held >= 121  # the grids: 121 bytes a point (test_atlas.py)
    assert held_with_store < 20  # the waves' indices and the chunks in flight
    assert all(isinstance(a, np.memmap) for a in streamed.values())
    assert not list(tmp_path.glob(".grid-*"))  # unlinked at once: a killed sweep leaves none behind
    for name, grid in in_memory.items():
        np.testing.assert_array_equal(streamed[name], grid, err_msg=name)
    assert np.sum(streamed["status"] == tc.Status.OK) > 120**2 / 2 and streamed["attempts"].min() > 0


def test_a_wave_holds_at_most_in_flight_chunks(monkeypatch):
    """A bridging wave of about 7,000 points in chunks of 4: some 1,700 chunks, but never more than
    ``IN_FLIGHT`` submitted and not yet merged (each merge reports progress)."""
    monkeypatch.setattr(atlas_module, "IN_FLIGHT", 16)

    class Counting(StandIn):
        submitted = merged = most = 0

        def submit(self, *args):
            Counting.submitted += 1
            Counting.most = max(Counting.most, Counting.submitted - Counting.merged)
            return super().submit(*args)

    def progress(done, total):
        Counting.merged += 1

    out = atlas(tc.Params(), AXES, SEED, chunk_size=4, executor=Counting(), progress=progress, search=False)
    assert Counting.submitted > 1000 and Counting.most == 16 + 1
    assert np.all(out["status"] >= 0)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 2))
def test_the_nearest_solved_point_is_the_first_nearest(seed, ndim):
    rng = np.random.default_rng(seed)
    candidates = np.unique(rng.integers(0, 12, (rng.integers(1, 40), ndim)), axis=0)  # row-major, as argwhere
    points = rng.integers(0, 12, (25, ndim))
    brute = [np.argmin(np.sum((candidates - p) ** 2, axis=1)) for p in points]
    np.testing.assert_array_equal(_nearest(points, candidates, block=7), brute)


@pytest.mark.parametrize("band", [True, False])
def test_the_waves_reach_every_point(band):
    out = atlas(tc.Params(), AXES, SEED, chunk_size=256, executor=StandIn(band=band), search=True)
    assert np.all(out["status"] >= 0) and np.all(out["attempts"] + out["searched"] > 0)


def test_grids_that_cannot_be_mapped_stay_in_memory(tmp_path, monkeypatch, capsys):
    def no_space(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atlas_module, "_mapped", no_space)
    out = atlas(tc.Params(), AXES, SEED, chunk_size=256, executor=StandIn(), store=tmp_path, search=False)
    message = capsys.readouterr().err.strip().splitlines()
    assert message == [
        f"store: the result grids are kept in memory, not in {tmp_path} ([Errno 28] No space left on device)"
    ]
    assert not isinstance(out["status"], np.memmap) and np.all(out["status"] >= 0)


def test_orbits_of_the_untracked_period_are_walked_from_not_tracked():
    """An orbit of period ``atlas.UNTRACKED_PERIOD`` (8) goes to the walks from its own state:
    no track chunk holds one (the rule doubles some periods, so later waves have them too), the
    seed's walks start from the seed's state, and its point counts the attempt."""
    tasks = []

    class Recording(StandIn):
        def submit(self, fn, kind, qs, periods, *rest):
            tasks.append((kind, np.array(qs), periods))
            return super().submit(fn, kind, qs, periods, *rest)

    seed_q = np.array([0.5, 0.2, -0.1])
    out = atlas(tc.Params(), AXES, {(80, 60): (seed_q, 8)}, chunk_size=256, executor=Recording(), search=False)
    assert atlas_module.UNTRACKED_PERIOD == 8
    tracked = np.concatenate([periods for kind, _, periods in tasks if kind == "track"])
    assert len(tracked) > 1000 and tracked.max() < 8 and np.any(tracked == 4)
    kind, qs, _ = tasks[0]
    assert kind == "settle" and np.array_equal(qs, seed_q[None])
    assert out["attempts"][80, 60] == 1 and out["status"][80, 60] == tc.Status.OK


@pytest.mark.parametrize("walk_finds_one", [True, False])
def test_the_seed_is_the_centres_settle_walk_and_find_gait_only_where_it_finds_none(monkeypatch, walk_finds_one):
    """``sweep``'s seed: the settle chunk from the default start at the grid's centre (a worker's
    warm-up), with no ``find_gait``; where that walk gives no stable gait, ``find_gait`` from the
    centre outwards. The atlas itself is not run here."""
    from tcaacg_jax.analysis import search

    calls, seeds = [], {}

    def walk(kind, walker, n_iter):
        calls.append(("walk", kind, float(walker.trig), n_iter))
        status = tc.Status.OK if walk_finds_one else tc.Status.FALL_BACK
        return {"status": np.array([status]), "max_abs_eig": [0.5], "q": np.array([[1.0, 2.0, 3.0]]), "period": [2]}

    def gait(walker):
        calls.append(("find_gait", float(walker.trig)))
        found = float(walker.trig) == 0.3  # not at the centre: the next nearest cell
        return search.Gait(status="ok" if found else "no_gait", period=1, fixed_point=[4.0, 5.0, 6.0])

    monkeypatch.setattr(atlas_module, "warm_up", walk)
    monkeypatch.setattr(search, "find_gait", gait)
    monkeypatch.setattr(atlas_module, "atlas", lambda base, axes, found, **_: seeds.update(found))
    monkeypatch.setattr(atlas_module, "to_dataset", lambda *args: None)
    tc.sweep({"trig": [0.1, 0.2, 0.3]}, workers=1, n_iter=7, progress=False)
    if walk_finds_one:
        assert calls == [("walk", "settle", 0.2, 7)]
        ((cell, (q, period)),) = seeds.items()
        assert cell == (1,) and q.tolist() == [1.0, 2.0, 3.0] and period == 2
    else:
        assert calls == [("walk", "settle", 0.2, 7), ("find_gait", 0.2), ("find_gait", 0.1), ("find_gait", 0.3)]
        ((cell, (q, period)),) = seeds.items()
        assert cell == (2,) and q.tolist() == [4.0, 5.0, 6.0] and period == 1
