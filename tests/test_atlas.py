"""The atlas sweep: continuation from a seed over a small grid around p2, the same in one chunk
and in many, resumable from its store, and failures carried as codes."""

import json
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import P2, assert_same_atlas
from hypothesis import given, settings
from hypothesis import strategies as st

import tcaacg_jax as tc
from tcaacg_jax.analysis.atlas import InProcessExecutor, atlas, breakdown, breakdown_line, to_dataset
from tcaacg_jax.analysis.attractors import tracked_attractors
from tcaacg_jax.model.params import PARAMETER_FIELDS

AXES = {"r0": np.array([0.105, 0.11, 0.115]), "trig": np.array([-0.3, -0.25, -0.2, 0.6])}


@pytest.fixture(scope="module")
def base():
    return tc.Params(**P2)


@pytest.fixture(scope="module")
def seeds(p2_gait):
    return {(1, 1): np.asarray(p2_gait.q)}


@pytest.fixture(scope="module")
def one_chunk(base, seeds):
    # Every wave in one chunk; continuation only (the find_gait search: test_atlas_gaits.py).
    return atlas(base, AXES, seeds, chunk_size=16, search=False)


def test_atlas_continues_from_the_seed_and_carries_failure_codes(one_chunk, p2_gait):
    status = one_chunk["status"]
    assert status.shape == (3, 4) and np.all(status >= 0)  # every point was computed
    assert status[1, 1] == tc.Status.OK and one_chunk["period"][1, 1] == 1
    np.testing.assert_allclose(one_chunk["q"][1, 1], np.asarray(p2_gait.q), atol=1e-8)
    assert np.sum(status[:, :3] == tc.Status.OK) >= 6  # continuation reached the neighbours
    assert np.all(status[:, 3] != tc.Status.OK)  # trig = 0.6: pushoff before liftoff, no gait here
    ok = status == tc.Status.OK
    assert np.all(one_chunk["max_abs_eig"][ok] < 1) and np.all(one_chunk["speed"][ok] > 0.5)


def test_the_host_holds_121_bytes_a_grid_point(one_chunk):
    # The README's "Memory against grid size": without a store, the host's share grows by this much a point.
    assert sum(a.nbytes for a in one_chunk.values()) == 121 * one_chunk["status"].size


class CountingExecutor(InProcessExecutor):
    def __init__(self):
        self.submitted = 0

    def submit(self, fn, /, *args, **kwargs):
        self.submitted += 1
        return super().submit(fn, *args, **kwargs)


def test_many_chunks_and_a_resumed_store_give_the_same_atlas(base, seeds, one_chunk, tmp_path):
    calls, first = [], CountingExecutor()
    many = atlas(
        base,
        AXES,
        seeds,
        chunk_size=4,
        store=tmp_path,
        executor=first,
        progress=lambda d, t: calls.append(d),
        search=False,
    )
    assert calls[-1] == 12 and first.submitted > 3
    files = sorted(tmp_path.glob("*.npz"))
    assert len(files) == first.submitted
    files[-1].unlink()  # as if interrupted before the last chunk was written
    again = CountingExecutor()
    resumed = atlas(base, AXES, seeds, chunk_size=4, store=tmp_path, executor=again, search=False)
    assert again.submitted == 1  # only the lost chunk is recomputed
    for out in (many, resumed):
        assert_same_atlas(out, one_chunk)


def test_a_bridging_wave_walks_from_the_nearest_gait_without_tracking_it(base, p2_gait, tmp_path):
    """trig = 0.6 has no gait, so the waves from the seed (index 0) stop at index 1 and never reach
    indices 2 and 3; the bridging wave walks both from the seed's orbit (the nearest solved
    point) at their own parameters, as ``attractors_batch`` does, with no tracking chunk."""
    axes = {"trig": np.array([-0.25, 0.6, 0.6, -0.26])}
    out = atlas(base, axes, {(0,): np.asarray(p2_gait.q)}, store=tmp_path, search=False)
    ok = out["status"] == tc.Status.OK
    assert ok.tolist() == [True, False, False, True] and out["attempts"][3] == 1
    kinds = {re.fullmatch(r".*-wave0002-([a-z]+)\d+\.npz", f.name)[1] for f in tmp_path.glob("*-wave0002-*.npz")}
    assert kinds == {"settle"}  # wave 0: the seed, wave 1: index 1, wave 2: the bridging wave
    walked = tc.attractors_batch(jnp.asarray(p2_gait.q)[None], base.replace(trig=jnp.array([-0.26])), 120)
    assert int(walked.status[0]) == tc.Status.OK and int(walked.period[0]) == out["period"][3]
    np.testing.assert_allclose(out["q"][3], np.asarray(walked.q[0]), atol=1e-9)


@pytest.mark.slow
def test_a_store_made_without_the_search_resumes_into_it(base, seeds, tmp_path):
    """The waves before the search are the same with or without it, so the store's key leaves
    ``search`` out: a rerun with the search loads every continuation chunk, computes only the
    search's chunks (and the waves after it), and equals a run with the search from scratch."""
    atlas(base, AXES, seeds, chunk_size=4, store=tmp_path, search=False)
    before = {f.name for f in tmp_path.glob("*.npz")}
    again, calls = CountingExecutor(), []
    resumed = atlas(
        base,
        AXES,
        seeds,
        chunk_size=4,
        store=tmp_path,
        executor=again,
        search=True,
        progress=lambda *c: calls.append(c),
    )
    new = {f.name for f in tmp_path.glob("*.npz")} - before
    assert resumed["searched"].any() and any("-search" in name for name in new)
    # Progress counts the searched points too: the total grows by them, and ends done.
    assert calls[0][1] == 12 and calls[-1] == (12 + resumed["searched"].sum(),) * 2
    assert again.submitted == len(new)  # nothing of the first run was computed again
    assert_same_atlas(resumed, atlas(base, AXES, seeds, chunk_size=4, search=True))


def test_the_batched_newton_from_the_host_takes_the_steps_of_fixed_point(base, p2_gait):
    """``batches.newton`` (the attractor search's and ``find_gait``'s) runs ``fixed_point``'s
    passes from the host, a step only for the iterations still running: from a start on the
    gait, near it, on its unstable twin's side and on a fall, the same iterations as
    ``fixed_point`` itself, the same points and eigenvalues to the map's own precision, and the
    step from each point. G^P evaluated in another compiled program (or in another lane of one)
    differs by up to ~1e-10 here: the step size controller's decisions move with the last bits.
    So where one of the two stops on a residual within a factor 10 of the tolerance, the other
    may take one pass more, and the points then differ by that pass (~3e-9)."""
    from tcaacg_jax.analysis import batches
    from tcaacg_jax.hybrid.poincare import DEFAULT_CONFIG

    tol = 1e-9
    starts = np.asarray(p2_gait.q) + np.array([[0.0, 0, 0], [1e-3, 0, 0], [0.01, -0.005, 0.02], [-2.5, 0.0, 0.0]])
    walkers = base.replace(r0=jnp.full(len(starts), P2["r0"]))
    newton, infos = batches.newton(starts, walkers, DEFAULT_CONFIG, tol, 30, 32)
    for i, q0 in enumerate(starts):
        one = tc.fixed_point(jnp.asarray(q0), base)
        assert newton.status[i] == one.status and newton.converged[i] == one.converged
        if newton.iterations[i] == one.iterations:
            np.testing.assert_allclose(newton.q[i], one.q, rtol=0, atol=1e-9)
        else:  # the shorter one stopped on a residual that map noise could put either side of tol
            assert abs(int(newton.iterations[i]) - int(one.iterations)) == 1
            shorter = newton.residual[i] if newton.iterations[i] < one.iterations else one.residual
            assert tol / 10 < float(shorter) < tol
            np.testing.assert_allclose(newton.q[i], one.q, rtol=0, atol=1e-8)
        if one.converged:  # DG^P, from ~1e-10 differences in G^P's solves, differs by ~1e-7
            np.testing.assert_allclose(newton.eigenvalues[i], one.eigenvalues, rtol=0, atol=1e-6)
    assert list(newton.converged) == [True, True, True, False]
    assert float(newton.max_abs_eig[2]) > 1  # the saddle beside the gait (docs/model.md, "Finding gaits")
    _, info = tc.poincare_map(jnp.asarray(newton.q[0]), base)
    assert float(infos.speed[0]) == pytest.approx(float(info.speed), rel=1e-9)
    assert infos.status[3] != tc.Status.OK


def test_newton_stops_at_a_start_whose_own_step_fails(base, p2_gait, monkeypatch):
    """Newton has no residual to reduce from a start whose own step fails: one pass, the start
    kept (it used to halve a step made from the failed step's Jacobian five times more)."""
    from tcaacg_jax.analysis import batches
    from tcaacg_jax.hybrid.poincare import DEFAULT_CONFIG

    passes, step = [], batches.linearised_steps
    monkeypatch.setattr(batches, "linearised_steps", lambda *args: passes.append(1) or step(*args))
    start = np.asarray(p2_gait.q)[None] + np.array([[-2.5, 0.0, 0.0]])
    newton, infos = batches.newton(start, base.replace(r0=jnp.full(1, P2["r0"])), DEFAULT_CONFIG, 1e-9, 30, 32)
    assert len(passes) == 1 and infos.status[0] != tc.Status.OK
    assert not newton.converged[0] and newton.iterations[0] == 1
    np.testing.assert_array_equal(newton.q[0], start[0])


def test_tracking_in_a_mixed_block_follows_a_gait_down_to_small_spring_compression(base):
    """Four walkers, theta_trig -0.6 to 0.26 rad, tracked from r0 0.012 to 0.008 m in one
    vmapped block (the gait there does not depend on the trigger: it moves from theta_s' 0.336
    to 0.274 rad/s). With the mu column of DF in tracking's Newton passes, every member of such
    a block failed, though each arrives alone (so the atlas of a 41 x 23 grid lost its 46 gaits
    at r0 0.004 and 0.008 m); at fixed mu only the q columns are computed, and all arrive."""
    trig = np.linspace(-0.6, 0.3, 23)[[0, 7, 14, 21]]
    fields = {f: np.full(4, float(getattr(base, f))) for f in PARAMETER_FIELDS}
    found, _ = tracked_attractors(
        np.tile([0.3359999294110199, 0.17631825710915247, 0.32066380270517747], (4, 1)),
        np.ones(4, int),
        *(tc.Params(**{**fields, "r0": np.full(4, r0), "trig": trig}) for r0 in (0.012, 0.008)),
    )
    assert np.all(found.status == tc.Status.OK) and np.all(found.period == 1)
    np.testing.assert_allclose(
        found.q, np.tile([0.27393795398895743, 0.1441289488347183, 0.265555150613797], (4, 1)), atol=1e-8
    )
    assert np.all(np.abs(found.max_abs_eig - 0.68383) < 1e-4) and np.all(np.abs(found.speed - 0.22899) < 1e-5)


def test_a_tracking_queue_refills_its_lanes_without_changing_an_orbit(base):
    """20 orbits in one queue of 8 lanes (a lane whose orbit finishes takes the next) give what
    the same orbits give in queues that fit their lanes, orbit by orbit: the targets, r0 from
    0.002 to 0.03 m, take different numbers of sub-steps, and some cannot be followed."""
    n = 20
    fields = {f: np.full(n, float(getattr(base, f))) for f in PARAMETER_FIELDS}
    qs = np.tile([0.3359999294110199, 0.17631825710915247, 0.32066380270517747], (n, 1))
    ones = np.ones(n, int)
    p_src = tc.Params(**{**fields, "r0": np.full(n, 0.012)})
    p_tgt = tc.Params(**{**fields, "r0": np.linspace(0.002, 0.03, n), "trig": np.linspace(-0.6, 0.26, n)})
    whole, starts = tracked_attractors(qs, ones, p_src, p_tgt)
    parts = [  # quarters: 5 orbits each, within the 8 lanes
        tracked_attractors(qs[h], ones[h], *(jax.tree_util.tree_map(lambda a, h=h: a[h], p) for p in (p_src, p_tgt)))
        for h in (slice(i, i + 5) for i in range(0, n, 5))
    ]
    status = np.concatenate([h[0].status for h in parts])
    np.testing.assert_array_equal(whole.status, status)
    assert 0 < np.sum(status == tc.Status.OK) < n  # a mix of arrivals and orbits left to the walks
    # Lanes round differently in the last bits (XLA's elemental emitters, ``hybrid/programs.py``), and
    # tracking's corrections stop at 1e-9 residuals: the orbits agree to ~1e-7, where an orbit
    # carried over from a lane's previous target would be off by its whole sub-step.
    for name in ("q", "max_abs_eig", "speed"):
        np.testing.assert_allclose(
            getattr(whole, name), np.concatenate([getattr(h[0], name) for h in parts]), atol=1e-7
        )
    np.testing.assert_allclose(starts, np.concatenate([h[1] for h in parts]), atol=1e-7)


def test_a_walk_queue_refills_its_lanes_without_changing_a_walk(base, p2_gait):
    """20 walks in one queue of 4 lanes (``batches.walks``: a lane whose walk has ended takes the
    next) give what the same walks give 4 at a time, in one round each: starts around p2's gait,
    some of which fall, 0 to 60 steps, every other walk stopping once settled."""
    from tcaacg_jax.analysis import batches
    from tcaacg_jax.hybrid.poincare import DEFAULT_CONFIG

    n, rng = 20, np.random.default_rng(1)
    starts = np.asarray(p2_gait.q) + rng.normal(0, [0.05, 0.02, 0.1], (n, 3))
    walkers = base.replace(r0=jnp.full(n, P2["r0"]))
    n_steps, tol = rng.integers(0, 60, n), np.where(np.arange(n) % 2, batches.NEVER_SETTLES, 1e-6)
    whole = batches.walks(starts, walkers, n_steps, tol, DEFAULT_CONFIG, lanes=4)
    parts = [
        batches.walks(
            starts[h], jax.tree_util.tree_map(lambda a, h=h: a[h], walkers), n_steps[h], tol[h], DEFAULT_CONFIG, lanes=4
        )
        for h in (slice(i, i + 4) for i in range(0, n, 4))
    ]
    states, infos, status = (np.concatenate(x) for x in zip(*[(p[0], p[1].step_time, p[2]) for p in parts]))
    np.testing.assert_array_equal(whole[2], status)
    assert 0 < np.sum(status == tc.Status.OK) < n  # walks that end on a fall, and walks that walk
    np.testing.assert_allclose(whole[0], states, rtol=0, atol=1e-9)
    np.testing.assert_allclose(whole[1].step_time, infos, rtol=0, atol=1e-9)


def test_atlas_dataset_is_labelled_and_saves_to_netcdf(base, one_chunk, tmp_path):
    ds = to_dataset(one_chunk, base, AXES)
    assert ds["fixed_point"].dims == ("r0", "trig", "component")
    np.testing.assert_array_equal(ds["r0"].values, AXES["r0"])
    assert ds.attrs["k"] == 100.0 and ds.attrs["tcaacg_jax_version"] == tc.__version__
    path = tmp_path / "atlas.nc"
    ds.to_netcdf(path)
    import xarray as xr

    back = xr.load_dataset(path)
    for name in ds.data_vars:
        np.testing.assert_array_equal(back[name].values, ds[name].values, err_msg=name)


def test_dask_local_cluster_gives_the_same_atlas(base, seeds, one_chunk):
    from dask import distributed

    # Worker threads in this process share its compiled programs; worker processes would each
    # compile them again (minutes) and test nothing more of the executor path.
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster,
        distributed.Client(cluster) as client,
    ):
        out = atlas(base, AXES, seeds, chunk_size=16, executor=client.get_executor(), search=False)
    assert_same_atlas(out, one_chunk)


def test_a_sweep_on_workers_warms_each_worker_up_before_the_first_chunk():
    from tcaacg_jax.analysis.atlas import WARM_UP_KINDS, solve_chunk, sweep, warm_up

    class Recording(InProcessExecutor):  # runs each task at once, so a broken warm-up raises here
        calls = []

        def submit(self, fn, /, *args, **kwargs):
            self.calls.append((fn, args[0]))
            return super().submit(fn, *args, **kwargs)

    ds = sweep({"trig": [-0.25]}, {"k": 100.0, "r0": 0.11}, workers=2, executor=Recording(), progress=False)
    assert Recording.calls[:2] == [(warm_up, kind) for kind in WARM_UP_KINDS]
    assert all(fn is solve_chunk for fn, _ in Recording.calls[2:]) and len(Recording.calls) > 2
    assert int(ds["status"].values[0]) == tc.Status.OK


def test_paper_numbers_and_the_breakdown_read_the_atlas_by_the_papers_definitions():
    import xarray as xr

    from tcaacg_jax.paper.samples import paper_numbers

    r0, trig = np.array([0.07, 0.08, 0.11, 0.14]), np.array([-0.45, -0.35, -0.19])
    status = np.zeros((4, 3), int)
    status[3, 0] = tc.Status.FALL_BACK
    eig = np.full((4, 3), 0.5)
    eig[3, 2] = 1.2  # walks at r0 0.14, trig -0.19 but unstable
    klass = np.array([[0, 1, 1], [0, 2, 2], [2, 2, 2], [2, 2, 2]])
    speed = np.array([[0.5] * 3, [0.6] * 3, [0.9, 1.0, 1.1], [1.2, 1.3, 1.4]])
    dims = ("r0", "trig")
    ds = xr.Dataset(
        {"status": (dims, status), "max_abs_eig": (dims, eig), "pushoff_class": (dims, klass), "speed": (dims, speed)},
        coords={"r0": r0, "trig": trig},
    )
    b = breakdown(ds.assign(period=(dims, np.where(klass == 0, 2, 1))))
    assert b == {
        "points": 12,
        "walk": 11,
        "stable": 10,
        "stable_by_period": {1: 8, 2: 2},
        "failures": {"fall_back": 1},
    }
    line = "11 of 12 points walk, 10 stable (8 period 1, 2 period 2); no gait: fall_back 1"
    assert breakdown_line(b) == line
    assert breakdown_line(json.loads(json.dumps(b))) == line  # as numbers.json holds it
    numbers = paper_numbers(ds)
    assert numbers["extension_r0"] == 0.08
    assert numbers["max_stable_r0_at_trig_-0.19"] == 0.11
    assert numbers["max_stable_r0_by_trig"] == {-0.45: 0.11, -0.35: 0.14, -0.19: 0.11}
    assert numbers["speed_range_p_ssp"] == (1.0, 1.3)  # r0 > 0.1 and -0.4 < trig < -0.1, stable


@settings(max_examples=3, deadline=None)
@given(
    r0=st.tuples(st.floats(0.0, 0.159), st.floats(0.0, 0.159)),
    trig=st.tuples(st.floats(-0.6, 0.3), st.floats(-0.6, 0.3)),
)
def test_atlas_of_random_grids_gives_every_point_a_code_and_finite_values(base, seeds, one_chunk, r0, trig):
    """2 x 2 grids anywhere in the valid ranges, seeded with p2's gait (mostly not a gait there),
    run through the module's compiled programs: every point is computed and has a status code;
    a point with a gait has a period of 1, 2, 4 or 8 and is an orbit to 1e-9 (stable, or an
    unstable one that a walk passed close to: r0 0.116, trig -0.443 gives one of period 8 with
    |lambda| 2.3); every variable is finite except ``max_abs_eig`` and ``residual``, which may be
    inf where there is no gait."""
    axes = {"r0": np.sort(np.array(r0)), "trig": np.sort(np.array(trig))}
    out = atlas(base, axes, {(0, 0): seeds[(1, 1)]}, chunk_size=16, search=False)
    status = out["status"]
    assert np.all((status >= 0) & (status < len(tc.STATUS_NAMES)))
    ok = status == tc.Status.OK
    assert np.all(np.isin(out["period"][ok], [1, 2, 4, 8])) and np.all(out["residual"][ok] <= 1e-9)
    for name, value in out.items():
        if name in ("max_abs_eig", "residual"):
            assert np.all(np.isfinite(value[ok])), name
        elif np.issubdtype(np.asarray(value).dtype, np.floating):
            assert np.all(np.isfinite(value)), name
