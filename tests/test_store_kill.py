"""``tcaacg atlas --store`` killed with SIGKILL at several moments, then resumed: the resumed atlas
is the uninterrupted one, variable for variable, and only the chunks not finished before the
kill are computed again (counted by the chunk files a run creates or replaces). Then two chunk
files are truncated and garbled: the rerun recomputes exactly those two, says so once each on
stderr, and gives the same atlas again.

Each run is a fresh process (``tests/killed_atlas.py``) that loads its compiled programs from
the suite's persistent cache; slow tier: eight processes."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from tcaacg_jax.hybrid.files import TEMPORARIES

pytestmark = pytest.mark.slow

HERE = Path(__file__).parent
# A line through p2 in chunks of two points: nine points, several chunks per wave.
FLAGS = ["--k", "100", "--r0", "0.09:0.13:9", "--trig", "-0.25", "--chunk", "2", "--workers", "1", "--no-search"]


def run_atlas(store: Path, out: Path, moment="none", n=0):
    """Run the atlas (killed at ``moment``, chunk ``n``); returns (return code, stderr)."""
    proc = subprocess.run(
        [sys.executable, str(HERE / "killed_atlas.py"), moment, str(n), *FLAGS, "--store", str(store), "-o", str(out)],
        capture_output=True,
        text=True,
        env={**os.environ, "JAX_PLATFORMS": "cpu"},
        timeout=900,
    )
    return proc.returncode, proc.stderr


def chunk_files(store: Path) -> dict:
    """{name: (inode, mtime_ns)} of the finished chunk files (not the temporaries, hidden files that
    end in .npz too): a rewritten chunk is a new inode."""
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in store.glob("*.npz") if not p.name.startswith(".")}


def changed(before: dict, after: dict) -> set:
    assert set(before) <= set(after), "a finished chunk disappeared"
    return {name for name in after if before.get(name) != after[name]}


def assert_same_dataset(path: Path, reference: Path):
    with xr.open_dataset(path) as ds, xr.open_dataset(reference) as ref:
        assert set(ds.data_vars) == set(ref.data_vars)
        for name in ref.data_vars:
            np.testing.assert_array_equal(ds[name].values, ref[name].values, err_msg=name)


def test_killed_atlas_resumes_to_the_uninterrupted_atlas(tmp_path):
    ref_store, store = tmp_path / "ref_store", tmp_path / "store"
    code, err = run_atlas(ref_store, tmp_path / "ref.nc")
    assert code == 0, err
    total = len(chunk_files(ref_store))
    assert total >= 6, f"the line needs at least 6 chunks to kill between them, got {total}"

    # Killed as the first chunk starts computing: nothing is stored.
    code, _ = run_atlas(store, tmp_path / "a.nc", "compute", 1)
    assert code == -signal.SIGKILL and chunk_files(store) == {}
    # Killed right after the second chunk is written: two chunks stored.
    code, _ = run_atlas(store, tmp_path / "b.nc", "saved", 2)
    assert code == -signal.SIGKILL
    two = chunk_files(store)
    assert len(two) == 2
    # Resumed, and killed halfway through writing its second computed chunk: one more stored,
    # the first two untouched, and only a temporary file of the half-written one.
    code, _ = run_atlas(store, tmp_path / "c.nc", "write", 2)
    assert code == -signal.SIGKILL
    three = chunk_files(store)
    assert len(changed(two, three)) == 1 and len(three) == 3
    assert len(list(store.glob(TEMPORARIES))) == 1
    assert not (tmp_path / "c.nc").exists()
    # Resumed to the end: only the unfinished chunks are computed.
    code, err = run_atlas(store, tmp_path / "d.nc")
    assert code == 0, err
    done = chunk_files(store)
    assert len(done) == total and len(changed(three, done)) == total - 3
    assert_same_dataset(tmp_path / "d.nc", tmp_path / "ref.nc")

    # A truncated and a garbled chunk: exactly those two are recomputed, each said once.
    names = sorted(done)
    truncated, garbled = store / names[1], store / names[-2]
    truncated.write_bytes(truncated.read_bytes()[:100])
    data = bytearray(garbled.read_bytes())
    middle = len(data) // 2
    data[middle : middle + 32] = bytes(b ^ 0xFF for b in data[middle : middle + 32])
    garbled.write_bytes(bytes(data))
    damaged = chunk_files(store)
    code, err = run_atlas(store, tmp_path / "e.nc")
    assert code == 0, err
    assert changed(damaged, chunk_files(store)) == {truncated.name, garbled.name}
    assert err.count("recomputing it") == 2 and truncated.name in err and garbled.name in err
    assert_same_dataset(tmp_path / "e.nc", tmp_path / "ref.nc")
