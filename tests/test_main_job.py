"""The README's main job, ``tcaacg atlas -o atlas.nc`` (the default 5 x 5 grid around p2, the
``find_gait`` search included), prints the breakdown the README quotes. A fresh process, as a
user runs it, with the suite's compilation cache; slow tier (minutes from a cold cache)."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def test_the_main_job_prints_the_breakdown_the_readme_quotes(tmp_path):
    quoted = re.search(r'it prints "([^"]+)"', README.replace("\n", " "))
    assert quoted, "the README's set-up no longer quotes what the main job prints"
    out = tmp_path / "atlas.nc"
    proc = subprocess.run(
        [sys.executable, "-m", "tcaacg_jax.cli", "atlas", "-o", str(out)],
        capture_output=True,
        text=True,
        env={**os.environ, "JAX_PLATFORMS": "cpu"},
        timeout=1500,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f"{quoted.group(1)}; written to {out}" in proc.stdout, proc.stdout
