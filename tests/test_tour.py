"""The tour notebook (examples/tour.ipynb) runs, at its tiny size: its code cells in order in one
namespace, as a kernel would run them (no Jupyter needed), and what each step made is there."""

import json
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "tour.ipynb"


@pytest.mark.slow  # it compiles most of the package's programs: 18 minutes on 2 cores shared with other jobs
def test_tour_notebook_runs_at_a_tiny_size(tmp_path, monkeypatch):
    monkeypatch.setenv("TCAACG_TOUR", "tiny")
    monkeypatch.chdir(tmp_path)
    cells = [c for c in json.loads(NOTEBOOK.read_text())["cells"] if c["cell_type"] == "code"]
    assert all(not c["outputs"] for c in cells)  # committed without outputs
    namespace = {}
    for i, cell in enumerate(cells):
        exec(compile("".join(cell["source"]), f"{NOTEBOOK.name}, code cell {i + 1}", "exec"), namespace)
        plt.close("all")
    assert namespace["gait"].status == "ok" and namespace["gait"].period == 1
    assert (tmp_path / "tour_walk.gif").stat().st_size > 0
    assert namespace["atlas"]["status"].shape == (2, 2)
    assert namespace["codes"].shape == (3, 3) and namespace["codes"][1, 1] == 0  # the gait itself returns
    assert np.isfinite(float(namespace["dspeed"]))
    assert -0.6 <= namespace["best"]["optimum"]["trig"] <= 0.3  # within the default bounds
