"""``tcaacg atlas --scheduler ADDRESS``: the chunks run on the workers of a Dask distributed
scheduler, here a ``LocalCluster`` of two worker processes, and the atlas is the one computed in
this process. The workers share the tests' persistent compilation cache (``TCAACG_CACHE``,
inherited), so the local run first fills it and the workers load its programs."""

import numpy as np
import pytest
import xarray as xr

from tcaacg_jax.cli import main

distributed = pytest.importorskip("dask.distributed")

ATLAS = ["atlas", "--k", "100", "--r0", "0.105:0.11:2", "--trig", "-0.25", "--no-search"]


@pytest.mark.slow  # worker processes: 11 minutes on 2 cores shared with other jobs
def test_atlas_on_a_dask_cluster_equals_the_local_atlas(tmp_path, capsys):
    assert main([*ATLAS, "--workers", "1", "-o", str(tmp_path / "local.nc")]) == 0
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        assert main([*ATLAS, "--scheduler", cluster.scheduler_address, "-o", str(tmp_path / "cluster.nc")]) == 0
    local, remote = (xr.load_dataset(tmp_path / name) for name in ("local.nc", "cluster.nc"))
    assert np.all(local["status"].values == 0)  # both points walk: the comparison compares gaits
    np.testing.assert_array_equal(remote["status"].values, local["status"].values)
    np.testing.assert_allclose(remote["fixed_point"].values, local["fixed_point"].values, rtol=0, atol=1e-12)
    np.testing.assert_allclose(remote["speed"].values, local["speed"].values, rtol=1e-12)


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--scheduler", "tcp://127.0.0.1:9"], "--scheduler: no Dask scheduler reached at tcp://127.0.0.1:9"),
        (["--scheduler", "tcp://127.0.0.1:9", "--workers", "2"], "--workers: not with --scheduler"),
    ],
)
def test_scheduler_mistakes_are_one_line_and_exit_2(tmp_path, capsys, extra, message):
    assert main([*ATLAS, *extra, "-o", str(tmp_path / "a.nc")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tcaacg: error: " + message) and err.count("\n") == 1
