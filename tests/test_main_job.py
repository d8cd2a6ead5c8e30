"""The README's main job, the ``tcaacg atlas`` of its set-up command (the paper's 161 x 91 grid of
Fig. 3 at k = 100, by continuation), prints the breakdown the README quotes. A fresh process, as a
user runs it, with the suite's compilation cache; slow tier (minutes)."""

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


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
    assert f"{quoted.group(1)}; written to {out}" in proc.stdout, proc.stdout
