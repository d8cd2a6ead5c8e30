"""Event-time root finding: the Illinois method (modified regula falsi) for optimistix.

diffrax locates an event inside the step ``[t_prev, t_next]`` where the guard changed sign;
the guard is evaluated on the step's dense interpolant. Bisection needs ~40 evaluations to
reach 1e-12 s; Newton is fast but can leave the bracket at a kink of a min of guards. The
Illinois method keeps the bracket (so it cannot diverge) and converges superlinearly (order
~1.44): the false-position point ``t = (a f(b) - b f(a)) / (f(b) - f(a))`` replaces the end
of the same sign, and an end kept twice in a row has its value halved. The derivative of the
event time comes from the implicit function theorem (optimistix's ``ImplicitAdjoint``), so it
does not depend on the method.
"""

from typing import Any, ClassVar

import equinox as eqx
import jax.numpy as jnp
import optimistix as optx
from jaxtyping import Array, Float, Int, PyTree, Scalar


class _IllinoisState(eqx.Module):
    lower: Scalar
    upper: Scalar
    f_lower: Float[Array, ""]
    f_upper: Float[Array, ""]
    kept: Int[Array, ""]  # which end was kept last: -1 lower, +1 upper, 0 none yet
    error: Float[Array, ""]


class Illinois(optx.AbstractRootFinder):
    """Root of a scalar function bracketed by ``options["lower"]``, ``options["upper"]``
    (values of opposite sign, or zero at an end). Stops when ``|f| <= ftol`` or the bracket
    is narrower than ``atol + rtol |t|``."""

    rtol: float
    atol: float
    ftol: float
    norm: ClassVar = jnp.abs

    def init(self, fn, y, args, options: dict[str, Any], f_struct, aux_struct, tags) -> _IllinoisState:
        del y, aux_struct, tags
        lower = jnp.asarray(options["lower"], f_struct.dtype)
        upper = jnp.asarray(options["upper"], f_struct.dtype)
        f_lower, _ = fn(lower, args)
        f_upper, _ = fn(upper, args)
        return _IllinoisState(
            lower=lower,
            upper=upper,
            f_lower=f_lower,
            f_upper=f_upper,
            kept=jnp.array(0),
            error=jnp.array(jnp.inf, f_struct.dtype),
        )

    def step(self, fn, y, args, options, state: _IllinoisState, tags):
        del y, options, tags
        a, b, fa, fb = state.lower, state.upper, state.f_lower, state.f_upper
        secant = (a * fb - b * fa) / (fb - fa)
        midpoint = 0.5 * (a + b)
        inside = jnp.isfinite(secant) & (secant >= jnp.minimum(a, b)) & (secant <= jnp.maximum(a, b))
        t = jnp.where(inside, secant, midpoint)
        ft, aux = fn(t, args)
        replace_upper = jnp.sign(ft) == jnp.sign(fb)
        new = _IllinoisState(
            lower=jnp.where(replace_upper, a, t),
            upper=jnp.where(replace_upper, t, b),
            f_lower=jnp.where(replace_upper, jnp.where(state.kept == -1, fa / 2, fa), ft),
            f_upper=jnp.where(replace_upper, ft, jnp.where(state.kept == 1, fb / 2, fb)),
            kept=jnp.where(replace_upper, -1, 1),
            error=ft,
        )
        return t, new, aux

    def terminate(self, fn, y, args, options, state: _IllinoisState, tags):
        del fn, args, options, tags
        narrow = jnp.abs(state.upper - state.lower) <= self.atol + self.rtol * jnp.abs(y)
        return narrow | (jnp.abs(state.error) <= self.ftol), optx.RESULTS.successful

    def postprocess(self, fn, y, aux, args, options, state, tags, result) -> tuple[Scalar, Any, dict[str, PyTree]]:
        return y, aux, {}
