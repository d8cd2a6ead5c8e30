"""Sine and cosine as polynomials in array operations, for every angle the model's phases use.

Why: XLA:CPU computes ``jnp.sin`` and ``jnp.cos`` with a scalar library call per element, about
13 ns each on one core of this machine, against about 0.5 ns for a multiply-add, which XLA
vectorises. A Dopri8 step of single support made 45 of those calls per walker (13 evaluations of
the field, three angles each, and the guards), 560 of the step's ~880 ns. Written as arithmetic,
XLA fuses and vectorises them with the rest of the step: a sine and a cosine together cost about
10 ns, and the batched map runs ~2x faster (README, "Performance"; its cost: larger programs, which
compile in ~1.3x the time).

Method (Cephes, S. L. Moshier, ``sin.c``): with ``k`` the integer nearest ``x / (pi/2)``,
``z = x - k pi/2`` (``|z| <= pi/4``, pi/2 in three parts so that ``k pi/2`` loses nothing for
``|x| < 2^30``), then

    sin z = z + z^3 S(z^2),      cos z = 1 - z^2/2 + z^4 C(z^2),

S and C Cephes's minimax polynomials of degree 5, and ``k mod 4`` picks ``(sin x, cos x)`` from
``(sin z, cos z), (cos z, -sin z), (-sin z, -cos z), (-cos z, sin z)``. Error within 1.5 units in
the last place on ``|x| <= 1e4`` (``tests/test_sincos.py``), where XLA's is within 0.5: results
move in the last bits, and an adaptive solve by up to its tolerance. The model's angles stay
within a few radians; beyond ``2^30`` rad the reduction loses accuracy. Non-finite angles give NaN.

Derivatives are ``d sin = cos dx`` and ``d cos = -sin dx`` (``jax.custom_jvp``), exact to the
same rounding, not the polynomials' own. On numpy input (values on the host) numpy's functions
answer, so host-side checks do not compile a program per operation.
"""

import jax
import jax.numpy as jnp
import numpy as np

from .params import namespace

_SIN = (
    1.58962301576546568060e-10,
    -2.50507477628578072866e-8,
    2.75573136213857245213e-6,
    -1.98412698295895385996e-4,
    8.33333333332211858878e-3,
    -1.66666666666666307295e-1,
)
_COS = (
    -1.13585365213876817300e-11,
    2.08757008419747316778e-9,
    -2.75573141792967388112e-7,
    2.48015872888517045348e-5,
    -1.38888888888730564116e-3,
    4.16666666666665929218e-2,
)
# pi/2 = _HALF_PI[0] + _HALF_PI[1] + _HALF_PI[2]; the first two have trailing zero bits, so k times
# them is exact for |k| < 2^29.
_HALF_PI = (2 * 7.85398125648498535156e-1, 2 * 3.77489470793079817668e-8, 2 * 2.69515142907905952645e-15)


def _horner(x, coefficients):
    value = coefficients[0]
    for c in coefficients[1:]:
        value = value * x + c
    return value


@jax.custom_jvp
@jax.jit
def _sin_cos(x):
    k = jnp.round(x * (2 / np.pi))
    z = ((x - k * _HALF_PI[0]) - k * _HALF_PI[1]) - k * _HALF_PI[2]
    zz = z * z
    sin_z = z + z * zz * _horner(zz, _SIN)
    cos_z = 1.0 - 0.5 * zz + zz * zz * _horner(zz, _COS)
    quadrant = k - 4.0 * jnp.floor(0.25 * k)  # k mod 4, in 0..3
    odd = (quadrant == 1.0) | (quadrant == 3.0)
    sin, cos = jnp.where(odd, cos_z, sin_z), jnp.where(odd, sin_z, cos_z)
    return jnp.where(quadrant >= 2.0, -sin, sin), jnp.where((quadrant == 1.0) | (quadrant == 2.0), -cos, cos)


@_sin_cos.defjvp
def _sin_cos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    sin, cos = _sin_cos(x)
    return (sin, cos), (cos * dx, -sin * dx)


def sin_cos(x):
    """``(sin x, cos x)`` elementwise, x in rad (any shape): one reduction serves both."""
    if namespace(x) is np:
        return np.sin(x), np.cos(x)
    return _sin_cos(jnp.asarray(x))


def sin(x):
    """``sin x`` elementwise (``sin_cos``)."""
    return sin_cos(x)[0]


def cos(x):
    """``cos x`` elementwise (``sin_cos``)."""
    return sin_cos(x)[1]
