"""Parameters: batchable pytree, clear errors for values outside their valid ranges, and the
same derived quantities on the host as in traced code."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tcaacg_jax as tc
from tcaacg_jax.model.guards import time_scale
from tcaacg_jax.model.liftoff import min_swing_angle


@pytest.mark.parametrize(
    "kwargs, name, text",
    [
        (dict(k=-1.0), "k", "k > 0"),
        (dict(k=0.0), "k", "k > 0"),
        (dict(r0=-0.01), "r0", "0 <= r0 < l"),
        (dict(r0=1.0), "r0", "0 <= r0 < l"),
        (dict(r0=0.6, l=0.5), "r0", "0 <= r0 < l"),
        (dict(b=0.0), "b", "0 < b <= l"),
        (dict(b=1.2), "b", "0 < b <= l"),
        (dict(m_b=0.0), "m_b", "m_b > 0"),
        (dict(g=-9.81), "g", "g > 0"),
        (dict(trig=float("nan")), "trig", "finite"),
        (dict(slope=float("inf")), "slope", "finite"),
        (dict(r0=np.array([0.1, 0.2, 1.5])), "r0", "0 <= r0 < l"),
        (dict(mode="impulsive", energy=-1.0), "energy", "energy >= 0"),
    ],
)
def test_invalid_parameter_raises_naming_it_and_its_range(kwargs, name, text):
    with pytest.raises(ValueError) as err:
        tc.Params(**kwargs)
    assert f"parameter {name}" in str(err.value)
    assert text in str(err.value)


def test_unknown_mode_raises():
    with pytest.raises(ValueError, match="mode must be one of"):
        tc.Params(mode="rocket")


def test_spring_fields_are_not_checked_for_rigid_legs():
    p = tc.Params(mode="passive", k=-1.0, r0=5.0)
    assert float(p.r0_eff) == 0.0 and float(p.energy_per_step) == 0.0


def test_fields_broadcast_to_one_batch_shape_and_index():
    p = tc.Params(r0=np.linspace(0.0, 0.15, 4), trig=-0.3)
    assert p.shape == (4,)
    assert all(getattr(p, n).shape == (4,) for n in ("k", "trig", "m_b"))
    assert p[2].shape == () and float(p[2].r0) == pytest.approx(0.1)
    assert p.energy_per_step.shape == (4,)


def test_params_are_float64_pytrees_that_vmap():
    p = tc.Params(k=np.array([100.0, 300.0]))
    assert p.k.dtype == jnp.float64
    out = jax.vmap(lambda p: p.k * p.r0**2)(p)
    np.testing.assert_allclose(out, [100 * 0.11**2, 300 * 0.11**2])


def test_mismatched_shapes_raise():
    with pytest.raises(ValueError, match="do not broadcast"):
        tc.Params(k=np.ones(3), r0=np.full(2, 0.1))


@pytest.mark.parametrize("mode", ["spring", "impulsive", "passive"])
def test_derived_quantities_on_the_host_equal_the_traced_ones(mode):
    """``Params.on_host`` gives numpy leaves, on which the formulas evaluate with numpy
    (``namespace``); jitted, the same formulas give the same numbers."""
    p = tc.Params(k=np.array([50.0, 100.0]), r0=0.11, l=np.array([1.0, 0.9]), energy=0.02, mode=mode)
    host = p.on_host()
    assert all(isinstance(x, np.ndarray) for x in jax.tree_util.tree_leaves(host))
    for quantity in (min_swing_angle, time_scale, lambda p: p.energy_per_step, lambda p: p.r0_eff):
        on_host = quantity(host)
        assert isinstance(on_host, np.ndarray)
        np.testing.assert_allclose(on_host, jax.jit(quantity)(p), rtol=1e-15, atol=0)
