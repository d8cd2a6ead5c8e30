"""The README's main job, the ``tcaacg atlas`` of its set-up command (the paper's 161 x 91 grid of
Fig. 3 at k = 100, by continuation), prints the breakdown the README quotes. A fresh process, as a
user runs it, with the suite's compilation cache; slow tier (minutes).

The counts are checked to ``TOLERANCE`` points, not to the last one: which failure code a point
without a gait gets, and whether a walk near a boundary settles, is decided by the last bits of the
solves, and those depend on the CPU XLA compiles for. The same code (34a07d8) printed "9742 ...
fall_back 800, flight 3404, stall 170, late_liftoff 379, aperiodic 156" on the machine it was
committed on and "9743 ... fall_back 806, flight 3408, stall 170, late_liftoff 385, aperiodic 139"
on the AMD EPYC of the next session (2026-12-24); the polynomial sines and cosines then moved
late_liftoff by 33. The stable gaits' counts were the same in all three."""

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()
TOLERANCE = 75  # points: 0.5 % of the grid; the largest difference seen between CPUs and builds is 33


def counts(line: str) -> dict:
    """The counts of a breakdown line (``analysis.atlas.breakdown_line``) by what they count."""
    walk, points, stable = re.match(r"(\d+) of (\d+) points walk, (\d+) stable", line).groups()
    out = {"walk": int(walk), "points": int(points), "stable": int(stable)}
    out |= {f"period {p}": int(n) for n, p in re.findall(r"(\d+) period (\d+)", line)}
    return out | {name: int(n) for name, n in re.findall(r"([a-z_]+) (\d+)", line.split("no gait:")[1])}


def test_the_main_job_prints_the_breakdown_the_readme_quotes(tmp_path):
    quoted = re.search(r'it prints "([^"]+)"', README.replace("\n", " "))
    assert quoted, "the README's set-up no longer quotes what the main job prints"
    command = re.search(r"\.venv/bin/tcaacg atlas ([^&]*?) -o atlas\.nc &&", README)
    assert command, "the README's set-up no longer runs `tcaacg atlas ... -o atlas.nc`"
    out = tmp_path / "atlas.nc"
    proc = subprocess.run(
        [sys.executable, "-m", "tcaacg_jax.cli", "atlas", *shlex.split(command.group(1)), "-o", str(out)],
        capture_output=True,
        text=True,
        env={**os.environ, "JAX_PLATFORMS": "cpu"},
        timeout=2400,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    printed = re.search(rf"(\d+ of \d+ points walk[^\n]*); written to {re.escape(str(out))}", proc.stdout)
    assert printed, proc.stdout
    expected, got = counts(quoted.group(1)), counts(printed.group(1))
    assert got.keys() == expected.keys() and got["points"] == expected["points"], (printed.group(1), quoted.group(1))
    off = {key: got[key] - expected[key] for key in expected if abs(got[key] - expected[key]) > TOLERANCE}
    assert not off, (printed.group(1), off)
