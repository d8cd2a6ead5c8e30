"""Shared fixtures. JAX compile time dominates small tests, so every jitted function is
compiled once per session: tests share parameter objects and configs (static fields are
part of the compile key)."""

import os
import sys
from pathlib import Path

# Compiled programs are shared through JAX's persistent cache: between the two xdist workers,
# and after each module frees its programs (below). Equinox's runtime checks are host
# callbacks, which that cache cannot hold; as NaNs (what the command line uses) it can.
os.environ.setdefault("EQX_ON_ERROR", "nan")
os.environ.setdefault("TCAACG_CACHE", str(Path(__file__).resolve().parents[1] / ".pytest_cache" / "jax"))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import tcaacg_jax as tc  # noqa: E402
from tcaacg_jax.hybrid import programs  # noqa: E402
from tcaacg_jax.model.params import PARAMETER_FIELDS  # noqa: E402

jax.config.update("jax_compilation_cache_dir", os.environ["TCAACG_CACHE"])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)

sys.path.insert(0, str(Path(__file__).parent))

# The paper's sample point p2 (docs/model.md, "The paper's sample points") and a start inside its small basin.
P2 = dict(k=100.0, r0=0.11, trig=-0.25)
P2_START = np.array([1.30, 0.55, 0.75])
# Walkers anywhere in the valid ranges the property tests draw from (trig [rad], r0 [m], k [N/m]).
WALKERS = dict(trig=st.floats(-0.6, 0.3), r0=st.floats(0.0, 0.159), k=st.floats(20.0, 500.0))
# Garcia et al. (1998) simplest walking model, in units of l and sqrt(l/g).
GARCIA = dict(mode="passive", b=1.0, l=1.0, g=1.0, slope=0.009)
GARCIA_START = np.array([0.2, 0.2, 0.18])


@pytest.fixture(scope="session")
def p2():
    return tc.Params(**P2)


@pytest.fixture(scope="session")
def p2_gait(p2):
    """The stable period-1 gait at p2 (FixedPoint)."""
    fp = tc.fixed_point(jnp.asarray(P2_START), p2)
    assert bool(fp.converged)
    return fp


@pytest.fixture(scope="session")
def garcia():
    return tc.Params(**GARCIA)


@pytest.fixture(scope="session")
def garcia_gait(garcia):
    fp = tc.fixed_point(jnp.asarray(GARCIA_START), garcia)
    assert bool(fp.converged)
    return fp


def assert_same_atlas(out: dict, reference: dict) -> None:
    """Every variable of two ``atlas`` results: integer codes exactly, floats to 1e-8 (NaN where NaN)."""
    assert set(out) == set(reference)
    for name, value in reference.items():
        if np.issubdtype(np.asarray(value).dtype, np.floating):
            np.testing.assert_allclose(out[name], value, atol=1e-8, rtol=0, err_msg=name)
        else:
            np.testing.assert_array_equal(out[name], value, err_msg=name)


def params_dict(p: "tc.Params") -> dict:
    """A scalar Params as the plain dict the scipy reference takes."""
    return {**{n: float(getattr(p, n)) for n in PARAMETER_FIELDS}, "mode": p.mode}


# Compiled programs are kept while they fit, so that tests in other modules reuse them, and
# released where a worker nears its memory-mapping limit (``hybrid/programs.py``: the cause of
# the suite's earlier "Fatal Python error: Aborted").
_PEAK = {"mappings": 0, "rss": 0, "releases": 0}
_MAX_MAPPINGS = programs.mapping_limit()


@pytest.fixture(autouse=True)
def _bound_compiled_programs():
    """After each test: ``release_if_crowded``, and the process's peaks."""
    yield
    if _MAX_MAPPINGS:
        _PEAK["mappings"] = max(_PEAK["mappings"], programs.memory_mappings())
        _PEAK["rss"] = max(_PEAK["rss"], programs.rss_bytes())
        _PEAK["releases"] += programs.release_if_crowded()


def _peak_line(worker: str, peak: dict) -> str:
    return (
        f"[{worker}] peak memory mappings {peak['mappings']} (limit {_MAX_MAPPINGS}), "
        f"peak RSS {peak['rss'] / 2**30:.2f} GiB, compiled programs released {peak['releases']} times"
    )


_REPORTS = []


def pytest_sessionfinish(session):
    """Each test process's peak memory mappings and RSS, and how often it released its programs:
    an xdist worker hands them to the controller (``pytest_testnodedown``)."""
    if hasattr(session.config, "workeroutput"):
        session.config.workeroutput["peak"] = dict(_PEAK)
    elif _MAX_MAPPINGS and not _REPORTS and _PEAK["mappings"]:
        _REPORTS.append(_peak_line("main", _PEAK))


def pytest_testnodedown(node, error):
    peak = getattr(node, "workeroutput", {}).get("peak")
    if peak and _MAX_MAPPINGS:
        _REPORTS.append(_peak_line(node.gateway.id, peak))


def pytest_terminal_summary(terminalreporter):
    for line in _REPORTS:
        terminalreporter.write_line(line)
