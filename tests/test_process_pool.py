"""The process pool of ``tcaacg atlas`` (``analysis.atlas.RespawningPool``): two spawned workers
give the in-process atlas, a task whose worker process dies runs again in a new pool, and an
atlas whose worker dies inside a chunk completes with the same result."""

import numpy as np
import pytest
from conftest import P2, assert_same_atlas

import tcaacg_jax as tc
from tcaacg_jax.analysis.atlas import RespawningPool, atlas, process_pool


def test_a_task_whose_worker_dies_runs_again_in_a_new_pool(tmp_path, capsys):
    from dying_task import die_once

    pool = RespawningPool(2)
    try:
        futures = [pool.submit(die_once, str(tmp_path / "marker"), k) for k in range(3)]
        assert [f.result() for f in futures] == [0, 1, 2]
    finally:
        pool.shutdown()
    assert "a worker process died; its chunk runs again in a new pool" in capsys.readouterr().err


def test_a_task_that_always_kills_its_worker_fails_after_the_retries(tmp_path):
    from concurrent.futures.process import BrokenProcessPool

    from dying_task import die_once

    pool = RespawningPool(1, retries=0)
    try:
        with pytest.raises(BrokenProcessPool):
            pool.submit(die_once, str(tmp_path / "marker"), 0).result()
    finally:
        pool.shutdown()


@pytest.mark.slow
def test_two_worker_processes_give_the_in_process_atlas_even_when_one_dies_mid_chunk(p2_gait, tmp_path, capsys):
    base = tc.Params(**P2)
    axes = {"r0": np.array([0.105, 0.11, 0.115]), "trig": np.array([-0.3, -0.25])}
    seeds = {(1, 1): np.asarray(p2_gait.q)}
    local = atlas(base, axes, seeds, chunk_size=4, search=False)
    pool = process_pool(2)
    try:
        pooled = atlas(base, axes, seeds, chunk_size=4, search=False, executor=pool, workers=2)
        assert_same_atlas(pooled, local)
        # The worker of the first chunk to finish dies before returning it: the pool runs that
        # chunk again in a new pool and the atlas completes, variable for variable the same.
        from dying_task import DyingOnce

        capsys.readouterr()
        dying = DyingOnce(pool, str(tmp_path / "marker"))
        assert_same_atlas(atlas(base, axes, seeds, chunk_size=4, search=False, executor=dying, workers=2), local)
        assert (tmp_path / "marker").exists()
        assert "a worker process died; its chunk runs again in a new pool" in capsys.readouterr().err
    finally:
        pool.shutdown()
