"""Parameter derivatives of gaits by the implicit function theorem (``sensitivity.py``):
they agree with central finite differences of re-solved fixed points, in forward and reverse
mode; the metrics jit and vmap over parameter points; and the derivative comes with a flag
that is False where the gait is not a smooth function of the parameters.

Compile time dominates. ``sensitivity`` jits its pieces (Newton, the orbit, its first- and
second-order jets) separately, so eager calls share them: the finite differences and the
flag tests run on one compilation, forward mode (``jax.linearize``) and reverse mode
(``jax.grad``) on one more, and only the jit-of-vmap test compiles a program of its own.
Run time after compilation is about a second."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import WALKERS
from hypothesis import given, settings
from hypothesis import strategies as st

import tcaacg_jax as tc
from tcaacg_jax.analysis.sensitivity import Smoothness, gait_fixed_point, gait_metrics

# Tight tolerances for the derivatives. At rtol 1e-13 the map itself is rounding noise at ~1e-11
# (Newton's residual floors at 2e-12-1.5e-11 from one start to the next), so Newton stops at 1e-10.
TIGHT = tc.SolverConfig(rtol=1e-13, atol=1e-14, event_tol=1e-14)
TIGHT_REVERSE = tc.SolverConfig(rtol=1e-13, atol=1e-14, event_tol=1e-14, adjoint="reverse")
NEWTON_TOL = 1e-10
# The finite differences' fixed points, a decade tighter again: at TIGHT the differences carried
# that noise divided by the step, up to 1.1e-6 relative in d speed / d trig at p2, twice the
# tolerance they check (with the library's sines, steps of 1e-4 and 8e-4 instead of 2e-4 gave
# -8e-7 and -1.1e-6; the polynomial ones gave +1.1e-6 at 2e-4). Here the largest is 5e-8 for speed
# and mCoT and 1.2e-5 for the rest (d lambda_max / dk, the post-collision gait).
FD_CONFIG = tc.SolverConfig(rtol=1e-14, atol=1e-15, event_tol=1e-14)
FD_NEWTON_TOL = 1e-13  # below the floor: Newton runs until no step helps

# Derivatives with respect to theta = (trig [rad], r0 [m], k [N/m]).
STEPS = np.array([2e-4, 2e-5, 2e-2])  # finite-difference steps, ~2e-4 relative
# Walking points (r0, trig) with a start near their period-1 fixed point: p2 and a slower gait
# (pushoff in single support, class ext, stable), and a gait with post-collision pushoff
# (class none, unstable: lambda_max ~ 1.5; its map does not depend on trig at all).
POINTS = [
    (0.11, -0.25, [1.3077, 0.5501, 0.7511]),
    (0.10, -0.30, [1.1569, 0.5185, 0.7190]),
    (0.09, -0.42, [0.9528, 0.4736, 0.6577]),
]
CLASSES = [tc.PushoffClass.EXT, tc.PushoffClass.EXT, tc.PushoffClass.NONE]
ROWS = ("speed", "mcot", "max_abs_eig", "step_time")


def params_at(theta):
    return tc.Params(trig=theta[0], r0=theta[1], k=theta[2])


def metrics(theta, guess, config=TIGHT, tol=NEWTON_TOL, **thresholds):
    return gait_metrics(params_at(theta), guess, 1, config, tol=tol, **thresholds)


def quantities(theta, guess, config=TIGHT, tol=NEWTON_TOL):
    """The differentiated quantities ``[speed, mcot, max_abs_eig, step_time, q...]`` (7,),
    with the metrics as aux."""
    m = metrics(theta, guess, config, tol)
    return jnp.concatenate([jnp.stack([getattr(m, r) for r in ROWS]), m.q]), m


@pytest.fixture(scope="module")
def solved():
    """(theta, q*) at each walking point, checked to walk, converge and be smooth."""
    out = []
    for (r0, trig, guess), klass in zip(POINTS, CLASSES):
        theta = jnp.array([trig, r0, 100.0])
        m = metrics(theta, jnp.array(guess))
        assert bool(m.converged) and int(m.status) == tc.Status.OK
        assert bool(m.smooth) and int(m.reason) == Smoothness.SMOOTH
        assert int(m.pushoff_class[0]) == klass
        out.append((theta, m.q))
    return out


@pytest.fixture(scope="module")
def finite_differences(solved):
    """Fourth-order central differences of ``quantities`` (points, 7, 3), each evaluation a
    fresh Newton solve at ``FD_CONFIG`` from the unperturbed fixed point."""
    fds = []
    for theta, q in solved:
        cols = []
        for j, h in enumerate(STEPS):
            f = [quantities(theta.at[j].add(s * h), q, FD_CONFIG, FD_NEWTON_TOL)[0] for s in (2, 1, -1, -2)]
            cols.append((-f[0] + 8 * f[1] - 8 * f[2] + f[3]) / (12 * h))
        fds.append(np.stack(cols, axis=1))
    return np.stack(fds)


# The README's claims: speed and mCoT to 5e-7 relative, the rest to 5e-5 (the largest seen against
# FD_CONFIG's differences, 1.2e-5, is d lambda_max / dk at the post-collision gait); reverse =
# forward to 1e-13.
SPEED_MCOT_RTOL, OTHERS_RTOL, REVERSE_RTOL = 5e-7, 5e-5, 1e-13


def assert_matches(derivative, fd, rtol=SPEED_MCOT_RTOL):
    """Entry by entry to ``rtol`` relative. Entries that vanish (the post-collision gait does
    not see trig: the derivative is 0 and the differences ~1e-13) to 1e-11 absolute, far below
    every other entry (the smallest, d mcot / dk, is ~3e-4)."""
    np.testing.assert_allclose(np.asarray(derivative), np.asarray(fd), rtol=rtol, atol=1e-11)


def forward_jacobian(theta, guess, config=TIGHT):
    """Forward mode: the quantities' JVPs along the three basis tangents. ``jax.linearize``
    runs the custom tangent rule once (its matrices, the map's derivatives, from primals) and
    evaluates the linear rule on each tangent; ``jax.jacfwd`` gives the same numbers but under
    its vmap every jitted piece compiles again, which this file cannot afford."""
    _, jvp = jax.linearize(lambda th: quantities(th, guess, config)[0], theta)
    return jax.vmap(jvp, out_axes=1)(jnp.eye(3))


@pytest.mark.slow
def test_forward_mode_speed_and_mcot_match_finite_differences(solved, finite_differences):
    for (theta, q), fd in zip(solved, finite_differences):
        assert_matches(forward_jacobian(theta, q)[:2], fd[:2])


@pytest.mark.slow
def test_forward_mode_eigenvalue_step_time_and_fixed_point_match_finite_differences(solved, finite_differences):
    # lambda_max needs the derivative of D_qG^P along q*(p): second derivatives of the map.
    for (theta, q), fd in zip(solved, finite_differences):
        assert_matches(forward_jacobian(theta, q)[2:], fd[2:], rtol=OTHERS_RTOL)


@pytest.mark.slow
def test_reverse_mode_gradients_of_speed_and_mcot_match_forward_mode_and_finite_differences(solved, finite_differences):
    for (theta, q), fd in zip(solved, finite_differences):
        forward = np.asarray(forward_jacobian(theta, q))
        for row, name in enumerate(("speed", "mcot")):
            grad = jax.grad(lambda th: getattr(metrics(th, q, TIGHT_REVERSE), name))(theta)
            assert_matches(grad, fd[row])
            np.testing.assert_allclose(grad, forward[row], rtol=REVERSE_RTOL, atol=1e-11)


@pytest.mark.slow
def test_reverse_mode_gradient_of_max_abs_eig_matches_finite_differences(solved, finite_differences):
    theta, q = solved[0]
    grad = jax.grad(lambda th: metrics(th, q, TIGHT_REVERSE).max_abs_eig)(theta)
    assert_matches(grad, finite_differences[0, 2], rtol=OTHERS_RTOL)


@pytest.mark.slow
def test_metrics_jit_and_vmap_over_parameter_points(solved):
    # One program for all points (the only test that compiles one of its own, ~30 s).
    thetas = jnp.stack([theta for theta, _ in solved])
    guesses = jnp.stack([q for _, q in solved])
    batch = eqx.filter_jit(jax.vmap(metrics))(thetas, guesses)
    for i, (theta, q) in enumerate(solved):
        one = metrics(theta, q)
        for name in ("q", "speed", "mcot", "max_abs_eig", "margin", "condition"):
            np.testing.assert_allclose(np.asarray(getattr(batch, name)[i]), np.asarray(getattr(one, name)), rtol=1e-7)
        assert int(batch.reason[i]) == int(one.reason) == Smoothness.SMOOTH
        assert int(batch.pushoff_class[i, 0]) == int(one.pushoff_class[0])


@pytest.mark.slow
def test_fixed_point_derivative_in_forward_and_reverse_mode(solved, finite_differences):
    # gait_fixed_point alone, against the same finite differences of Newton's solutions:
    # forward mode (linearize: the tangent rule evaluated on each basis vector) and reverse
    # mode (grad, its transpose), which works with either adjoint.
    theta, q = solved[1]
    fd = finite_differences[1, 4:]

    def q_star(th, config=TIGHT):
        return gait_fixed_point(params_at(th), q, 1, config, tol=NEWTON_TOL).q

    _, tangent = jax.linearize(q_star, theta)
    for j in range(3):
        assert_matches(tangent(jnp.zeros(3).at[j].set(1.0)), fd[:, j], rtol=OTHERS_RTOL)
    for config in (TIGHT, TIGHT_REVERSE):
        assert_matches(jax.grad(lambda th: q_star(th, config)[0])(theta), fd[0], rtol=OTHERS_RTOL)


def test_flag_is_false_where_there_is_no_gait():
    # Newton from p2's start at a post-collision point: the walker falls back.
    fails = metrics(jnp.array([-0.5, 0.06, 100.0]), jnp.array([1.3, 0.55, 0.75]))
    assert int(fails.reason) == Smoothness.FAILED and not bool(fails.smooth)
    # At r0 = 0.12, trig = -0.2 Newton from p2's fixed point stalls (residual ~4e-4).
    stuck = metrics(jnp.array([-0.2, 0.12, 100.0]), jnp.array(POINTS[0][2]))
    assert int(stuck.reason) == Smoothness.NOT_CONVERGED and not bool(stuck.smooth)


@pytest.mark.slow  # 85 s, most of it compiling reverse mode through the metrics (the fast tier's 10-minute budget)
def test_flag_is_false_where_pushoff_switches_from_single_support_to_heel_strike():
    # At r0 = 0.09 the period-1 gait continues from trig = -0.37 (pushoff in single support,
    # starting at the trigger angle) to -0.38 (spring released at heel strike): bisect for
    # the boundary, where the trigger angle is reached exactly at heel strike.
    q = jnp.array([0.9628, 0.4750, 0.6621])  # near the fixed point at trig = -0.37
    lo, hi = -0.38, -0.37  # classes none, ext
    sides = {}
    for _ in range(15):  # to ~3e-7 in trig: much closer and Newton can stall on the kink itself
        mid = 0.5 * (lo + hi)
        m = metrics(jnp.array([mid, 0.09, 100.0]), q)
        assert bool(m.converged)
        if int(m.pushoff_class[0]) == tc.PushoffClass.EXT:
            hi, q, sides["ext"] = mid, m.q, (mid, m)
        else:
            lo, sides["none"] = mid, (mid, m)
    assert set(sides) == {"ext", "none"}
    for klass, (_, m) in sides.items():
        assert int(m.pushoff_class[0]) == tc.PushoffClass[klass.upper()]
        assert int(m.reason) == Smoothness.NEAR_SWITCH and not bool(m.smooth)
        assert float(m.margin) < 1e-6
    # The derivative is one-sided there: d speed / d trig jumps from 0 (the spring released at
    # heel strike does not see trig) to the value with pushoff in single support.
    slope = {
        klass: float(jax.grad(lambda th: metrics(th, m.q).speed)(jnp.array([trig, 0.09, 100.0]))[0])
        for klass, (trig, m) in sides.items()
    }
    assert abs(slope["none"]) < 1e-12 and abs(slope["ext"]) > 0.1
    # Away from the boundary the same gait is smooth again.
    assert bool(metrics(jnp.array([-0.36, 0.09, 100.0]), q).smooth)


@pytest.mark.slow
def test_flag_thresholds_are_tested_in_order(solved):
    theta, q = solved[0]
    assert int(metrics(theta, q, cond_max=1.0).reason) == Smoothness.SINGULAR
    assert int(metrics(theta, q, margin_tol=1.0).reason) == Smoothness.NEAR_SWITCH
    degenerate = metrics(theta, q, eig_tol=10.0)
    assert int(degenerate.reason) == Smoothness.EIG_DEGENERATE
    assert bool(degenerate.smooth) and not bool(degenerate.eig_smooth)


@settings(max_examples=6, deadline=None)
@given(
    **WALKERS,
    shift=st.floats(-0.3, 0.3),
)
def test_random_walkers_give_finite_metrics_and_gradients_and_a_flag(trig, r0, k, shift):
    """Walkers anywhere in the valid ranges, Newton from a start near p2's gait: most have no gait
    there. Every number that comes back is finite (placeholders where it fails), the reverse-mode
    gradient too, and a walker flagged smooth has a converged, walking orbit."""
    theta = jnp.array([trig, r0, k])
    theta_n = max(0.55, float(np.arccos(1.0 / (1.0 + r0))) + 0.01)  # on the Poincare section
    guess = jnp.array([1.3 + shift, theta_n, 0.75])
    m = metrics(theta, guess)
    assert 0 <= int(m.status) < len(tc.STATUS_NAMES) and int(m.reason) in set(Smoothness)
    for name in ("q", "speed", "mcot", "step_length", "step_time", "residual"):
        value = np.asarray(getattr(m, name))
        assert np.all(np.isfinite(value)) or (name == "residual" and int(m.reason) == Smoothness.FAILED), name
    grad = jax.grad(lambda th: metrics(th, guess).speed)(theta)
    assert np.all(np.isfinite(np.asarray(grad)))
    if bool(m.smooth):
        assert bool(m.converged) and int(m.status) == tc.Status.OK
    else:
        assert int(m.reason) != Smoothness.SMOOTH
