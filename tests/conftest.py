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

import tcaacg_jax as tc  # noqa: E402
from tcaacg_jax.model.params import PARAMETER_FIELDS  # noqa: E402

jax.config.update("jax_compilation_cache_dir", os.environ["TCAACG_CACHE"])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)

sys.path.insert(0, str(Path(__file__).parent))

# The paper's sample point p2 (docs/model.md, "The paper's sample points") and a start inside its small basin.
P2 = dict(k=100.0, r0=0.11, trig=-0.25)
P2_START = np.array([1.30, 0.55, 0.75])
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


def params_dict(p: "tc.Params") -> dict:
    """A scalar Params as the plain dict the scipy reference takes."""
    return {**{n: float(getattr(p, n)) for n in PARAMETER_FIELDS}, "mode": p.mode}


@pytest.fixture(scope="module", autouse=True)
def _release_compiled_programs():
    """Free each test module's compiled programs when it ends: one process holding every
    program of the suite ran out of memory mappings (vm.max_map_count) and aborted."""
    yield
    jax.clear_caches()
