"""``tcaacg walk``: finds and prints the gait, as text, JSON and a stride plot; and the
stride data behind the plot (the paper's Fig. 3 insets)."""

import json
import re

import numpy as np
import pytest
from conftest import P2

import tcaacg_jax as tc
from tcaacg_jax.cli import main

KEYS = {"status", "period", "fixed_point", "max_abs_eig", "speed", "mcot", "step_length", "step_time", "pushoff_class"}


def test_walk_json_reports_the_p2_gait(capsys, tmp_path, p2_gait):
    plot = tmp_path / "stride.png"
    code = main(
        [
            "walk",
            "--k",
            "100",
            "--r0",
            "0.11",
            "--trig",
            "-0.25",
            "--q0",
            "1.30,0.55,0.75",
            "--json",
            "--plot",
            str(plot),
        ]
    )
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and KEYS <= set(out)
    assert out["status"] == "ok" and out["period"] == 1 and out["pushoff_class"] == "ext"
    np.testing.assert_allclose(out["fixed_point"], np.asarray(p2_gait.q), atol=1e-8)
    assert out["max_abs_eig"] == pytest.approx(float(p2_gait.max_abs_eig), abs=1e-6) and out["max_abs_eig"] < 1
    assert out["mcot"] == pytest.approx(0.5 * P2["k"] * P2["r0"] ** 2 / (9.81 * out["step_length"]), rel=1e-12)
    assert out["speed"] == pytest.approx(out["step_length"] / out["step_time"], rel=1e-12)
    assert plot.stat().st_size > 10_000


def test_walk_text_output_reports_the_p2_gait_and_a_bad_parameter_exits_2(capsys, p2_gait):
    # The same walk as the JSON test (its compiled programs), printed as text.
    assert main(["walk", "--k", "100", "--r0", "0.11", "--trig", "-0.25", "--q0", "1.30,0.55,0.75"]) == 0
    text = capsys.readouterr().out
    assert "gait: period 1" in text and "(stable)" in text and "pushoff class    = ext" in text
    printed = re.search(r"fixed point \[theta_s', theta_n, theta_n'\] = \[(.*)\]", text).group(1)
    np.testing.assert_allclose([float(x) for x in printed.split(",")], np.asarray(p2_gait.q), atol=2e-8)
    assert main(["walk", "--k", "-5"]) == 2
    assert "parameter k" in capsys.readouterr().err


def test_stride_phases_and_events(p2, p2_gait):
    s = tc.stride(np.asarray(p2_gait.q), p2)
    assert s.t[0] == 0.0 and s.t[-1] == pytest.approx(s.liftoff_time)
    assert np.all(np.diff(s.t) >= 0)
    # the spring is enabled where theta_s = -trig, and (F_p > F_i already) pushes at once
    assert np.interp(s.trigger_time, s.t[s.phase < 2], s.theta_s[s.phase < 2]) == pytest.approx(0.25, abs=1e-6)
    assert s.pushoff_time == pytest.approx(s.trigger_time, abs=1e-6)
    ssp = s.phase == 1
    assert s.t[ssp].min() == pytest.approx(s.pushoff_time) and s.t[ssp].max() == pytest.approx(s.strike_time)
    assert np.all(s.F_p[ssp] >= 0) and s.r[-1] == pytest.approx(P2["r0"], abs=1e-9)
    assert np.all(np.isnan(s.F_p[s.phase == 2]))


@pytest.mark.slow
def test_atlas_and_plot_commands_write_a_dataset_and_a_figure(tmp_path):
    import xarray as xr

    nc, png = tmp_path / "a.nc", tmp_path / "a.png"
    args = [
        "atlas",
        "--k",
        "100",
        "--r0",
        "0.1:0.11:3",
        "--trig",
        "-0.27:-0.23:3",
        "--workers",
        "1",
        "--chunk",
        "16",
        "-o",
        str(nc),
    ]
    assert main(args) == 0
    ds = xr.load_dataset(nc)
    assert ds["status"].dims == ("r0", "trig") and ds["fixed_point"].shape == (3, 3, 3)
    assert np.all(ds["status"].values == 0) and np.all(ds["period"].values == 1)
    assert main(["plot", str(nc), "-o", str(png)]) == 0 and png.stat().st_size > 10_000
    three = ["--r0", "0:0.2:3", "--trig", "-0.3:-0.2:2", "--k", "100:200:2"]
    assert main(["atlas", *three, "-o", str(nc)]) == 2  # three ranges: a clear error
