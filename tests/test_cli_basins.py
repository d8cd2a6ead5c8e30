"""``tcaacg basins``: the three basin lengths of the gait it finds, the same as ``basin_lengths``
at that gait (the command walks them in blocks, ``basin_lengths`` in one vmapped program), and
a slice image; mistakes are one line and exit 2. Small grids: the block programs are those of
test_basins.py (any n), the single-point one has its n."""

import json

import numpy as np
import pytest
from conftest import P2, P2_START

from tcaacg_jax.analysis.basins import COORDS, DEFAULT_HALF_WIDTH, basin_lengths
from tcaacg_jax.cli import main

N = 11
PAPER_SCALE = np.array([5.75, 7.35, 0.195])  # the paper's scale factors of the three basin lengths
ARGV = ["basins", *[f"--{k}={v}" for k, v in P2.items()], "--q0=" + ",".join(map(str, P2_START))]


@pytest.mark.slow
def test_json_equals_basin_lengths_at_the_gait(capsys, p2):
    assert main([*ARGV, "--n", str(N), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["period"] == 1 and out["coords"] == list(COORDS) and out["n"] == N
    basin = basin_lengths(np.array(out["fixed_point"]), 1, p2, DEFAULT_HALF_WIDTH, N)
    np.testing.assert_allclose(out["lengths"], np.asarray(basin.lengths), rtol=1e-12)
    np.testing.assert_allclose(out["scaled"], np.asarray(basin.lengths) * PAPER_SCALE, rtol=1e-12)
    assert all(x > 0 for x in out["lengths"])  # the gait itself (delta = 0) returns along every coordinate


@pytest.mark.slow
def test_text_and_slice_image(capsys, tmp_path):
    image = tmp_path / "slice.png"
    assert main([*ARGV, "--n", "3", "--slice", "0,2", "-o", str(image)]) == 0
    text = capsys.readouterr().out
    assert all(name in text for name in COORDS) and f"written to {image}" in text
    assert image.stat().st_size > 5_000


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--n", "4"], "--n: expected an odd number >= 3"),
        (["--slice", "1,1", "-o", "{tmp}/s.png"], "--slice: expected two different coordinates"),
        (["--slice", "0,3", "-o", "{tmp}/s.png"], "--slice: expected two different coordinates"),
        (["--slice", "0,2"], "--slice: needs -o FILE.png"),
        (["-o", "{tmp}/s.png"], "--output: goes with --slice"),
        (["--slice", "0,2", "-o", "{tmp}/s.xyz"], "--output: matplotlib writes no .xyz files"),
        (["--trig", "2"], "--trig: parameter trig out of range"),
    ],
)
def test_mistakes_are_one_line_and_exit_2(capsys, tmp_path, argv, message):
    assert main(["basins", *[a.format(tmp=tmp_path) for a in argv]]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tcaacg: error: " + message) and err.count("\n") == 1
