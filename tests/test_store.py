"""The chunk store (``tcaacg_jax.analysis.store``): atomic writes, checked reads, concurrent writers."""

import multiprocessing
import os

import numpy as np
import pytest

from tcaacg_jax.analysis.store import CHECKSUM, load_chunk, save_chunk, store_key
from tcaacg_jax.hybrid import programs
from tcaacg_jax.hybrid.files import STALE_AFTER, remove_stale_temporaries
from tcaacg_jax.hybrid.solver import SolverConfig

KEYS = ("status", "q", "speed")


def chunk(n=5, value=1.0):
    return {"status": np.arange(n), "q": np.full((n, 3), value), "speed": np.linspace(0, value, n)}


def test_round_trip_and_a_missing_file(tmp_path, capsys):
    path = tmp_path / "c.npz"
    assert load_chunk(path, KEYS, 5) is None
    save_chunk(path, chunk())
    back = load_chunk(path, KEYS, 5)
    assert set(back) == set(KEYS) and back["status"].dtype == np.arange(1).dtype
    for name, value in chunk().items():
        np.testing.assert_array_equal(back[name], value)
    assert capsys.readouterr().err == ""
    assert os.listdir(tmp_path) == ["c.npz"]  # no temporary file left behind


@pytest.mark.parametrize(
    "damage", ["truncate", "garble", "empty", "no_checksum", "bad_checksum", "wrong_keys", "wrong_length"]
)
def test_a_bad_chunk_is_refused_with_one_line(tmp_path, capsys, damage):
    path = tmp_path / "c.npz"
    save_chunk(path, chunk())
    data = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "garble":
        middle = len(data) // 3
        path.write_bytes(data[:middle] + bytes(b ^ 0xFF for b in data[middle : middle + 64]) + data[middle + 64 :])
    elif damage == "empty":
        path.write_bytes(b"")
    elif damage == "no_checksum":
        np.savez(path, **chunk())  # what the atlas wrote before the store checked its files
    elif damage == "bad_checksum":
        np.savez(path, **chunk(value=2.0), **{CHECKSUM: np.asarray("0" * 64)})
    elif damage == "wrong_keys":
        save_chunk(path, {**chunk(), "extra": np.zeros(5)})
    elif damage == "wrong_length":
        save_chunk(path, chunk(n=4))
    assert load_chunk(path, KEYS, 5) is None
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("store: chunk ") and "recomputing" in err
    save_chunk(path, chunk())  # the caller recomputes and replaces it
    assert load_chunk(path, KEYS, 5) is not None


def _write_many(path, writer, times):
    """Write one chunk ``times`` times, each version filled with its own value."""
    for i in range(times):
        save_chunk(path, chunk(n=64, value=1000.0 * writer + i))


def test_two_processes_writing_one_chunk_never_corrupt_it(tmp_path, capsys):
    path = tmp_path / "c.npz"
    save_chunk(path, chunk(n=64, value=-1.0))
    ctx = multiprocessing.get_context("spawn")
    writers = [ctx.Process(target=_write_many, args=(path, w, 200)) for w in (1, 2)]
    for p in writers:
        p.start()
    reads = 0
    while any(p.is_alive() for p in writers) or reads < 10:
        out = load_chunk(path, KEYS, 64)
        assert out is not None
        value = out["q"][0, 0]
        assert np.all(out["q"] == value) and out["speed"][-1] == value  # one version, complete
        reads += 1
    for p in writers:
        p.join()
        assert p.exitcode == 0
    assert load_chunk(path, KEYS, 64)["q"][0, 0] in (1199.0, 2199.0)
    assert capsys.readouterr().err == "" and os.listdir(tmp_path) == ["c.npz"]


def test_a_killed_writers_temporary_file_is_removed_once_stale(tmp_path):
    save_chunk(tmp_path / "c.npz", chunk())
    stale, live = tmp_path / ".d.npz.abc.tmp", tmp_path / ".e.npz.def.tmp"
    stale.write_bytes(b"half a chunk")
    live.write_bytes(b"being written")
    old = stale.stat().st_mtime - STALE_AFTER - 1
    os.utime(stale, (old, old))
    assert remove_stale_temporaries(tmp_path) == 1
    assert sorted(os.listdir(tmp_path)) == [live.name, "c.npz"]


def test_store_key_covers_the_spec_the_solver_settings_and_the_source(monkeypatch):
    spec = {"base": {"k": 100.0}, "axes": {"r0": [0.1, 0.11]}, "n_iter": 120}
    key = store_key(spec)
    assert len(key) == 12 and key == store_key(dict(spec))
    assert key != store_key({**spec, "n_iter": 121})
    assert key != store_key(spec, SolverConfig(rtol=1e-10))
    assert key == store_key(spec, SolverConfig())
    # Edited code of the same version: its store is another one.
    monkeypatch.setattr(programs, "source_hash", lambda: "edited")
    assert key != store_key(spec)


def test_a_chunk_for_other_points_is_refused_with_one_line(tmp_path, capsys):
    path, points = tmp_path / "c.npz", np.array([[0, 1], [1, 0], [1, 1], [2, 0], [0, 2]])
    save_chunk(path, {**chunk(), "points": points})
    keys = (*KEYS, "points")
    assert load_chunk(path, keys, 5, {"points": points[::-1]}) is None
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "other points" in err
    assert load_chunk(path, keys, 5, {"points": points}) is not None
