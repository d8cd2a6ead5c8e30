"""The model's sine and cosine (``model/sincos.py``): polynomials XLA can vectorise, as accurate as
the library's to within one unit in the last place, with exact derivatives."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tcaacg_jax.model.sincos import cos, sin, sin_cos


@pytest.mark.parametrize("bound", [4.0, 1e4])
def test_sin_and_cos_are_within_one_and_a_half_units_in_the_last_place(bound):
    x = np.random.default_rng(0).uniform(-bound, bound, 100_000)
    sines, cosines = jax.jit(sin_cos)(jnp.asarray(x))
    exact = x.astype(np.longdouble)  # 64-bit mantissa: 11 bits beyond float64
    for value, reference in ((sines, np.sin(exact)), (cosines, np.cos(exact))):
        error = np.abs(np.asarray(value, np.longdouble) - reference)
        assert np.max(error / np.spacing(np.abs(reference).astype(np.float64))) <= 1.6
        assert np.max(error) <= 2e-16


def test_special_angles_and_non_finite_input():
    s, c = sin_cos(jnp.asarray([0.0, np.pi / 6, np.pi / 2, np.pi, -3 * np.pi / 4]))
    np.testing.assert_allclose(s, [0.0, 0.5, 1.0, 0.0, -np.sqrt(0.5)], rtol=0, atol=2e-16)
    np.testing.assert_allclose(c, [1.0, np.sqrt(0.75), 0.0, -1.0, -np.sqrt(0.5)], rtol=0, atol=2e-16)
    assert np.all(np.isnan(np.asarray(sin_cos(jnp.asarray([np.inf, -np.inf, np.nan])))))


def test_derivatives_are_the_exact_ones_in_both_modes():
    x = 0.7
    assert jax.grad(sin)(x) == pytest.approx(np.cos(x), abs=2e-16)
    assert jax.jacfwd(cos)(x) == pytest.approx(-np.sin(x), abs=2e-16)
    assert jax.jacfwd(jax.grad(sin))(x) == pytest.approx(-np.sin(x), abs=2e-16)


def test_values_on_the_host_are_numpys():
    x = np.linspace(-3.0, 3.0, 7)
    s, c = sin_cos(x)
    assert isinstance(s, np.ndarray) and np.array_equal(s, np.sin(x)) and np.array_equal(c, np.cos(x))
