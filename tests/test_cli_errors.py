"""Every mistake on the command line exits 2 with one line ``tcaacg: error: FLAG-OR-PATH: ...``,
before any computation; a result that cannot be written where asked is kept elsewhere; the
command line's and the library's Equinox setting (``EQX_ON_ERROR=nan``) is in effect on import."""

import errno
import importlib
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tcaacg_jax import cli

Q0 = "--q0: expected 3 comma-separated numbers thetadot_s,theta_n,thetadot_n"
OPT = ["optimise", "--objective", "speed"]

# (command line, how its one-line message starts after "tcaacg: error: "). In paths, {tmp} is a
# folder holding file.txt (text), empty.nc (zero bytes), other.nc (netCDF, not an atlas),
# atlas.nc (a small atlas) and dir/ (a folder).
CASES = [
    # walk: numbers, states, counts, modes, the plot path
    (["walk", "--q0", "1,2"], Q0 + ", got '1,2'"),
    (["walk", "--q0", "1,2,3,4"], Q0),
    (["walk", "--q0", "1,x,3"], Q0),
    (["walk", "--q0", ""], Q0),
    (["walk", "--q0", "1,nan,3"], "--q0: expected 3 finite numbers"),
    (["walk", "--q0", "-1,inf,3"], "--q0: expected 3 finite numbers"),
    (["walk", "--q0", "1.3,2.0,0.7"], "--q0: state q is off the Poincare section"),
    (["walk", "--k", "nan"], "--k: expected a finite number, got 'nan'"),
    (["walk", "--trig", "-inf"], "--trig: expected a finite number"),
    (["walk", "--r0", "abc"], "--r0: expected a number, got 'abc'"),
    (["walk", "--k", "1:2:3"], "--k: expected a number"),
    (["walk", "--k", "-5"], "--k: parameter k out of range"),
    (["walk", "--r0", "1.5"], "--r0: parameter r0 out of range"),
    (["walk", "--b", "0"], "--b: parameter b out of range"),
    (["walk", "--mode", "rocket"], "--mode: invalid choice: 'rocket'"),
    (["walk", "--steps", "0"], "--steps: expected a whole number >= 1"),
    (["walk", "--steps", "-3"], "--steps: expected a whole number >= 1"),
    (["walk", "--grid", "2.5"], "--grid: expected a whole number >= 1"),
    (["walk", "--k"], "--k: expected one argument"),
    (["walk", "--bogus"], "--bogus: unrecognized argument"),
    (["walk", "--plot", "{tmp}/missing/a.png"], "--plot: folder {tmp}/missing does not exist"),
    (["walk", "--plot", "{tmp}/dir"], "--plot: {tmp}/dir is a folder"),
    (["walk", "--plot", "{tmp}/file.txt/a.png"], "--plot: {tmp}/file.txt is not a folder"),
    (["walk", "--plot", "{tmp}/a.xyz"], "--plot: matplotlib writes no .xyz files"),
    (["walk", "--plot", "/proc/a.png"], "--plot: cannot write in folder /proc"),
    # atlas: ranges, too many ranges, grid values, counts, output and store paths
    (["atlas", "--r0", "0.1:0.2:0"], "--r0: in the range '0.1:0.2:0' (start:stop:count): expected a whole number >= 1"),
    (["atlas", "--r0", "0.1:0.2:2.5"], "--r0: in the range"),
    (["atlas", "--r0", "0.1:nan:3"], "--r0: in the range '0.1:nan:3' (start:stop:count): expected a finite number"),
    (["atlas", "--r0", "a:0.2:3"], "--r0: in the range 'a:0.2:3' (start:stop:count): expected a number"),
    (["atlas", "--r0", "0.1:0.2"], "--r0: expected a number or start:stop:count"),
    (["atlas", "--r0", "0.1:0.2:3:4"], "--r0: expected a number or start:stop:count"),
    (["atlas", "--r0", "0.2:0.1:3"], "--r0: a range of 3 points needs start < stop"),
    (["atlas", "--r0", "0.1:0.1:3"], "--r0: a range of 3 points needs start < stop"),
    (["atlas", "--r0", "0.1:0.2:1"], "--r0: a one-point range needs start == stop"),
    (["atlas", "--trig", "inf"], "--trig: expected a finite number"),
    (
        ["atlas", "--r0", "0:0.2:3", "--trig", "-0.3:-0.2:2", "--k", "100:200:2"],
        "--k, --r0, --trig: an atlas sweeps one or two",
    ),
    (["atlas", "--r0", "0.5:1.5:3"], "--r0: parameter r0 out of range"),
    (["atlas", "--k", "-10:100:3"], "--k: parameter k out of range"),
    (["atlas", "--workers", "0"], "--workers: expected a whole number >= 1"),
    (["atlas", "--chunk", "-1"], "--chunk: expected a whole number >= 1"),
    (["atlas", "--iter", "x"], "--iter: expected a whole number >= 1"),
    (["atlas", "--mode", "jet"], "--mode: invalid choice"),
    (["atlas", "-o", "{tmp}/missing/x.nc"], "--output: folder {tmp}/missing does not exist"),
    (["atlas", "-o", "{tmp}/dir"], "--output: {tmp}/dir is a folder"),
    (["atlas", "-o", "/proc/x.nc"], "--output: cannot write in folder /proc"),
    (["atlas", "-o", ""], "--output: empty file name"),
    (["atlas", "--store", "{tmp}/file.txt"], "--store: {tmp}/file.txt is a file, not a folder"),
    (["atlas", "--store", "{tmp}/file.txt/chunks"], "--store: {tmp}/file.txt is a file, not a folder"),
    (["atlas", "--store", "/proc/chunks"], "--store: cannot write in folder /proc"),
    # plot: the input file, the figure path, modes
    (["plot", "{tmp}/missing.nc"], "atlas: {tmp}/missing.nc does not exist"),
    (["plot", "{tmp}/dir"], "atlas: {tmp}/dir is not a file"),
    (["plot", "{tmp}/file.txt"], "atlas: {tmp}/file.txt is not a netCDF file"),
    (["plot", "{tmp}/empty.nc"], "atlas: {tmp}/empty.nc is not a netCDF file"),
    (["plot", "{tmp}/other.nc"], "atlas: {tmp}/other.nc is not an atlas written by tcaacg atlas"),
    (["plot", "{tmp}/atlas.nc", "-o", "{tmp}/missing/a.png"], "--output: folder {tmp}/missing does not exist"),
    (["plot", "{tmp}/atlas.nc", "-o", "{tmp}/dir"], "--output: {tmp}/dir is a folder"),
    (["plot", "{tmp}/atlas.nc", "-o", "{tmp}/a.xyz"], "--output: matplotlib writes no .xyz files"),
    (["plot", "{tmp}/atlas.nc", "--metric", "power"], "--metric: invalid choice: 'power'"),
    (["plot"], "atlas: required"),
    # figures: the output folder, the reused atlases, choices, counts
    (["figures", "--out", "{tmp}/file.txt"], "--out: {tmp}/file.txt is a file, not a folder"),
    (["figures", "--out", "/proc/figs"], "--out: cannot write in folder /proc"),
    (
        ["figures", "--out", "{tmp}/figs", "--atlas-k100", "{tmp}/missing.nc"],
        "--atlas-k100: {tmp}/missing.nc does not exist",
    ),
    (
        ["figures", "--out", "{tmp}/figs", "--atlas-basins-k100", "{tmp}/file.txt"],
        "--atlas-basins-k100: {tmp}/file.txt is not a",
    ),
    (["figures", "--resolution", "huge"], "--resolution: invalid choice"),
    (["figures", "--workers", "0"], "--workers: expected a whole number >= 1"),
    # optimise: required and conflicting flags, bounds, budgets
    (["optimise"], "--objective: required"),
    (["optimise", "--objective", "power"], "--objective: invalid choice"),
    (["optimise", "--objective", "mcot", "--max-mcot", "0.1"], "--max-mcot: goes with --objective speed"),
    (OPT + ["--min-speed", "1"], "--min-speed: goes with --objective mcot"),
    (OPT + ["--max-mcot", "-1"], "--max-mcot: expected a cost of transport > 0"),
    (OPT + ["--max-mcot", "nan"], "--max-mcot: expected a finite number"),
    (["optimise", "--objective", "mcot", "--min-speed", "-0.1"], "--min-speed: expected a speed >= 0"),
    (OPT + ["--vary", "trig,spin"], "--vary: expected distinct comma-separated fields"),
    (OPT + ["--vary", "trig,trig"], "--vary: expected distinct comma-separated fields"),
    (OPT + ["--vary", ""], "--vary: expected distinct comma-separated fields"),
    (OPT + ["--margin", "1.5"], "--margin: expected 0 <= margin < 1"),
    (OPT + ["--bounds", "trig=-0.6"], "--bounds: expected NAME=LO:HI"),
    (OPT + ["--bounds", "trig=a:b"], "--bounds: expected NAME=LO:HI"),
    (OPT + ["--bounds", "spin=0:1"], "--bounds: 'spin' is not one of"),
    (OPT + ["--bounds", "trig=0.3:-0.6"], "--bounds: expected LO < HI"),
    (OPT + ["--q0", "1,2"], Q0 + ", got '1,2'"),
    (OPT + ["--max-evals", "0"], "--max-evals: expected a whole number >= 1"),
    (OPT + ["--k", "0"], "--k: parameter k out of range"),
    # the command itself
    ([], "command: required"),
    (["fly"], "command: invalid choice: 'fly'"),
]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The folder of test files the table's paths name."""
    import xarray as xr

    tmp = tmp_path_factory.mktemp("cli")
    (tmp / "file.txt").write_text("not an atlas\n")
    (tmp / "empty.nc").write_bytes(b"")
    (tmp / "dir").mkdir()
    xr.Dataset({"x": ("n", np.arange(3.0))}).to_netcdf(tmp / "other.nc")
    status = np.zeros((2, 2), np.int64)
    xr.Dataset({"status": (("r0", "trig"), status)}, coords={"r0": [0.1, 0.11], "trig": [-0.3, -0.2]}).to_netcdf(
        tmp / "atlas.nc"
    )
    return tmp


@pytest.fixture
def no_computation(monkeypatch):
    """Every entry point into the computations raises: a mistake must be found before them."""

    def forbidden(*args, **kwargs):
        raise AssertionError("computation started before the input was checked")

    for module, name in [
        ("analysis.search", "find_gait"),
        ("analysis.atlas", "sweep"),
        ("paper.figures", "make_figures"),
        ("analysis.optimisation", "optimise"),
        ("paper.samples", "fig3_samples"),
        ("plots.atlas", "plot_atlas"),
        ("plots.atlas", "plot_metric"),
    ]:
        monkeypatch.setattr(importlib.import_module(f"tcaacg_jax.{module}"), name, forbidden)


@pytest.mark.parametrize("argv, message", CASES, ids=[" ".join(argv) or "(none)" for argv, _ in CASES])
def test_a_mistake_exits_2_with_one_line_naming_it(argv, message, files, no_computation, capsys):
    if "/proc/" in " ".join(argv) and not Path("/proc").is_dir():
        pytest.skip("no /proc here")
    start = time.perf_counter()
    code = cli.main([a.format(tmp=files) for a in argv])
    elapsed = time.perf_counter() - start
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("tcaacg: error: " + message.format(tmp=files)), err
    assert elapsed < 1.0


def test_the_help_still_works(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["atlas", "--help"])
    assert exit_.value.code == 0 and "start:stop:count (start < stop)" in capsys.readouterr().out


def test_a_result_that_cannot_be_written_is_kept_and_said_where(tmp_path):
    target = tmp_path / "atlas.nc"

    def write(name):  # the disk is full where the result was asked for
        if Path(name).parent == tmp_path:
            Path(name).write_text("half")
            raise OSError(errno.ENOSPC, "No space left on device")
        Path(name).write_text("result")

    with pytest.raises(cli.CliError) as err:
        cli.save_output("--output", target, write, note="; the chunks are in the store")
    message = str(err.value)
    assert message.startswith("--output: could not write") and "No space left on device" in message
    kept = Path(re.search(r"the result is in (\S+?);", message)[1])
    assert kept.read_text() == "result" and kept.suffix == ".nc" and message.endswith("the chunks are in the store")
    assert not target.exists() and os.listdir(tmp_path) == []  # no half file, no temporary left
    kept.unlink()


def test_a_written_result_replaces_the_old_one_whole(tmp_path):
    target = tmp_path / "fig.png"
    target.write_text("old")
    seen = []
    cli.save_output("--plot", target, lambda name: (seen.append(name), Path(name).write_text("new")))
    assert target.read_text() == "new" and os.listdir(tmp_path) == ["fig.png"]
    assert seen[0].endswith(".png") and Path(seen[0]).parent == tmp_path  # beside the target, same suffix
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask


SCRIPT = """
import jax, jax.numpy as jnp, equinox as eqx
import tcaacg_jax
check = jax.jit(lambda x: eqx.error_if(x, x > 0, "x must be <= 0"))
try:
    print(float(check(jnp.ones(()))))
except Exception as err:
    print(type(err).__name__)
"""


def test_importing_the_library_turns_equinox_checks_into_nans_unless_the_environment_says():
    """A failing walker's NaNs reach Lineax's checks inside a vmapped batch; raised, they would end
    the batch. Importing ``tcaacg_jax`` (after Equinox here) makes them NaNs; ``EQX_ON_ERROR`` wins."""
    env = {k: v for k, v in os.environ.items() if k != "EQX_ON_ERROR"}
    env["JAX_PLATFORMS"] = "cpu"

    def run(**extra):
        command = [sys.executable, "-c", SCRIPT]
        done = subprocess.run(command, env={**env, **extra}, capture_output=True, text=True, check=False)
        assert done.returncode == 0, done.stderr
        return done.stdout.split()[-1]

    assert run() == "nan"
    assert run(EQX_ON_ERROR="raise").endswith("RuntimeError")  # the check raised


def test_the_command_ends_with_its_status_and_its_output_complete():
    """``tcaacg`` as a process (``cli.command``) skips Python's teardown: what it printed must
    still arrive, through a pipe, with the status ``main`` returned (1: no gait; 2: a mistake)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # a pipe is block-buffered
    env["JAX_PLATFORMS"] = "cpu"
    command = [sys.executable, "-m", "tcaacg_jax.cli", "walk", "--mode", "passive"]
    done = subprocess.run([*command, "--json"], env=env, capture_output=True, text=True, check=False)
    assert done.returncode == 1, done.stderr
    assert json.loads(done.stdout)["status"] == "no_gait"  # nothing powers a passive walker on flat ground
    done = subprocess.run([*command, "--q0", "1,2"], env=env, capture_output=True, text=True, check=False)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.startswith("tcaacg: error: --q0") and done.stderr.count("\n") == 1
