"""Bad states raise clear errors at the API boundary."""

import re

import jax.numpy as jnp
import numpy as np
import pytest

import tcaacg_jax as tc


@pytest.mark.parametrize(
    "q, text",
    [
        (np.array([1.0, 0.55]), "shape (3,)"),
        (np.ones((2, 3)), "shape (3,)"),
        (np.array([np.nan, 0.55, 0.7]), "finite"),
        (np.array([1.3, np.inf, 0.7]), "finite"),
        (np.array([1.3, 0.30, 0.7]), "off the Poincare section"),  # below arccos(1/1.11) = 0.4497
        (np.array([1.3, 1.60, 0.7]), "off the Poincare section"),
    ],
)
def test_bad_state_raises(p2, q, text):
    with pytest.raises(ValueError, match=re.escape(text)):
        tc.poincare_map(q, p2)


def test_batched_params_to_single_map_raises():
    with pytest.raises(ValueError, match="batch shape"):
        tc.poincare_map(np.array([1.3, 0.55, 0.75]), tc.Params(k=np.ones(3) * 100))


def test_invalid_state_inside_a_batch_is_a_status_not_an_error(p2_gait):
    qs = jnp.stack([p2_gait.q, jnp.array([1.3, 0.30, 0.7])])
    _, info = tc.map_batch(qs, tc.Params(k=np.full(2, 100.0)))
    assert [tc.status_name(s) for s in info.status] == ["ok", "invalid_state"]


def test_stride_checks_its_state(p2):
    with pytest.raises(ValueError, match="off the Poincare section"):
        tc.stride(np.array([1.3, 0.2, 0.7]), p2)
