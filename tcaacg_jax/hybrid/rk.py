"""Dormand-Prince 8(7) for diffrax with its stages written out: the default solver of every phase.

What: ``Dopri8``, a ``diffrax.AbstractAdaptiveSolver`` that makes the same steps as
``diffrax.Dopri8`` (same tableau, same embedded error estimate, same dense output) but builds each
stage at trace time as a few ``jnp`` ops on the flat state, ``z_i = y0 + sum_j a_ij k_j`` with the
zero ``a_ij`` dropped, instead of diffrax's generic Runge-Kutta loop over a stage buffer (matrix
products against the full square tableau, pytree bookkeeping per stage). ``diffeqsolve`` with its
events, step-size controllers and adjoints (``ForwardMode``, ``RecursiveCheckpointAdjoint``) is
unchanged.

Why: on this model (states of 6 or 2 floats, vmapped over ~128 walkers on a CPU) diffrax's stage
machinery cost several times the vector field itself (issue 11: ~137 ns per lane per Dopri8
stage against ~20 ns for a hand-written Runge-Kutta loop). Written out, a Dopri8 step costs
~0.5-0.6 us per lane instead of 2-2.5 us (128 lanes, one core), and the batched map runs ~2.4x
faster (``benchmarks/bench_map.py``). Unrolled Dopri5 and Tsit5 (order 5) were measured too: ~6x
the steps at rtol 1e-11 and half the map throughput of this solver.

Source of the coefficients: read from diffrax itself, ``diffrax.Dopri8.tableau`` (Prince &
Dormand, "High order embedded Runge-Kutta formulae", J. Comp. Appl. Math. 7 (1981) 67-75: 8th
order, embedded 7th order error estimate, 14 stages with FSAL) and its dense output
``diffrax.Dopri8.interpolation_cls`` (Bogacki & Shampine, Comput. Math. Appl. 20 (1990) 15-24: a
polynomial in the stages, accurate enough for the event root find at this tolerance). Results
agree with ``diffrax.Dopri8`` to rounding per step; rounding in the error estimate can change an
accept/reject decision, so whole solves agree to the tolerance, not bit for bit.

For an ODE term ``dy/dt = f(t, y)`` a step of size ``h = t1 - t0`` [s] is

    k_i = h f(t0 + c_i h, z_i),  z_i = y0 + sum_{j<i} a_ij k_j,   y1 = y0 + sum_i b_i k_i,
    error estimate  e = sum_i (b_i - b^_i) k_i,

and the last stage is evaluated at the solution (``z_14 = y1``), so ``f(t1, y1)`` is the first
stage of the next step (FSAL) and a step costs 13 evaluations of ``f``.
"""

from typing import ClassVar

import diffrax
import jax
import jax.numpy as jnp
from equinox.internal import unvmap_any

_TABLEAU = diffrax.Dopri8.tableau
assert _TABLEAU.fsal and _TABLEAU.ssal  # the step below relies on both


class Dopri8(diffrax.AbstractAdaptiveSolver):
    """``diffrax.Dopri8`` with unrolled stages (module docstring).

    The solver state is ``f(t0, y0)`` (FSAL). ``dense_info`` is ``(y0, y1, k)`` with the stage
    increments ``k_i = h f_i`` stacked ``(14, *y.shape)``, exactly what ``diffrax.Dopri8`` gives,
    so diffrax's Dopri8 interpolation serves the dense output and the event root find.
    """

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar = diffrax.Dopri8.interpolation_cls

    def order(self, terms):
        del terms
        return 8

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)

    def init(self, terms, t0, t1, y0, args):
        del t1
        return terms.vf(t0, y0, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        f = solver_state
        if made_jump is not False:
            # After a discontinuity at t0 the carried f(t0-, y0) is stale: evaluate it again,
            # once for the whole batch, as diffrax's own FSAL solvers do.
            f = jax.lax.cond(unvmap_any(made_jump), lambda: terms.vf(t0, y0, args), lambda: f)
        h = terms.contr(t0, t1)
        # One jitted function for the 13 evaluations, so that they share one trace and JAX's
        # transformations (jvp, vmap, and the repeated passes of their loop rules) handle it
        # once: tracing the step with its Jacobian took 0.75x the time (docs/performance.md, "Atlas throughput").
        vf = jax.jit(lambda t, y, args: terms.vf(t, y, args))
        ks = [terms.prod(f, h)]
        for c_i, a_i in zip(_TABLEAU.c, _TABLEAU.a_lower):
            z = y0
            for a_ij, k_j in zip(a_i, ks):
                if a_ij != 0:
                    z = z + a_ij * k_j
            f = vf(t0 + c_i * (t1 - t0), z, args)
            ks.append(terms.prod(f, h))
        # The last z is y1 and the last f is f(t1, y1), the next step's first stage.
        y_error = sum(b * k for b, k in zip(_TABLEAU.b_error, ks) if b != 0)
        dense_info = {"y0": y0, "y1": z, "k": jnp.stack(ks)}
        return z, y_error, dense_info, f, diffrax.RESULTS.successful
