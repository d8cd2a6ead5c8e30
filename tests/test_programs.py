"""Bounding a long-running process (``hybrid/programs.py``): the mapping count is read, and
compiled programs are released past the bound, not before."""

import jax
import jax.numpy as jnp
import pytest

from tcaacg_jax.hybrid import programs


@pytest.mark.skipif(programs.mapping_limit() is None, reason="no /proc here")
def test_release_if_crowded_releases_compiled_programs_past_the_bound_only():
    f = jax.jit(lambda x: jnp.sin(x) + 1)
    f(jnp.ones(3))
    assert programs.memory_mappings() > 0 and programs.rss_bytes() > 0
    assert not programs.release_if_crowded(fraction=1.0)
    assert f._cache_size() == 1
    assert programs.release_if_crowded(fraction=0.0)
    assert f._cache_size() == 0
