"""The map's Jacobian by autodiff, forward and reverse mode, agrees with central finite
differences, event times moving with the state included."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tcaacg_jax as tc

# Tight tolerances so that finite differences resolve 1e-6 relative.
FORWARD = tc.SolverConfig(rtol=1e-13, atol=1e-14, event_tol=1e-14)
# Forward and reverse mode differentiate two programs that XLA compiles apart, whose rounding
# differs, so their solves can take different step sequences (at p2's gait the primal inside the
# forward-mode program differs from the plain map's by 1.3e-11), and the Jacobians differ by the
# map's sensitivity to the step sequence: at FORWARD's rtol 1e-13, 5.1e-9 here, and 1.4e-8 when XLA
# compiles the same code at LLVM optimisation level 1, more than the 1e-8 checked. At 1e-14, 2.5e-9.
FORWARD_1E14 = tc.SolverConfig(rtol=1e-14, atol=1e-15, event_tol=1e-14)
REVERSE_1E14 = tc.SolverConfig(rtol=1e-14, atol=1e-15, event_tol=1e-14, adjoint="reverse")


def central_difference(f, x, h=1e-4):
    """Fourth-order central differences (five-point stencil), column by column: the
    second-order ones need h ~ 1e-5 here, where truncation is already 1e-6 relative. ``h`` is
    a scalar or one step per column."""
    h = jnp.broadcast_to(jnp.asarray(h, jnp.float64), x.shape)
    cols = []
    for j in range(x.shape[0]):
        e = jnp.zeros(x.shape[0]).at[j].set(h[j])
        cols.append((-f(x + 2 * e) + 8 * f(x + e) - 8 * f(x - e) + f(x - 2 * e)) / (12 * h[j]))
    return jnp.stack(cols, axis=1)


def theta_of(p):
    """The differentiated parameters (trig [rad], r0 [m], k [N/m])."""
    return jnp.array([float(p.trig), float(p.r0), float(p.k)])


def with_theta(p, theta):
    return p.replace(trig=theta[0], r0=theta[1], k=theta[2])


def jacobians(q, p):
    """d(q_next, step_time)/dq (3 x 3, 3) and d(q_next, step_time)/d theta (3 x 3, 3) by forward
    mode. Every test takes both from this one call: the map's tangent rule compiles once per
    set of differentiated inputs (q and theta here), so asking for q alone in one test and
    theta alone in another would compile it twice."""

    def outputs(q, theta):
        q_next, info = tc.poincare_map(q, with_theta(p, theta), FORWARD)
        return q_next, info.step_time

    (dq_dq, dq_dtheta), (dt_dq, dt_dtheta) = jax.jacfwd(outputs, argnums=(0, 1))(q, theta_of(p))
    return (dq_dq, dt_dq), (dq_dtheta, dt_dtheta)


@pytest.fixture(scope="module")
def walking_points(p2, p2_gait):
    post = p2.replace(trig=-0.5, r0=0.06)  # post-collision pushoff
    fp_post = tc.fixed_point(jnp.array([0.9, 0.4, 0.6]), post)
    return [
        (p2_gait.q, p2),  # pushoff in single support (ext)
        (p2_gait.q + jnp.array([0.01, 0.002, -0.05]), p2),
        (fp_post.q, post),
    ]


def test_forward_jacobian_matches_finite_differences(walking_points):
    for q, p in walking_points:
        # Not a jit closing over p: the map's own program takes p as an argument, so the three
        # points share one compilation (a closure would bake p in and compile three times).
        def f(q):
            return tc.poincare_map(q, p, FORWARD)[0]

        jac = jacobians(q, p)[0][0]
        fd = central_difference(f, q)
        scale = np.max(np.abs(np.asarray(fd)))
        np.testing.assert_allclose(np.asarray(jac), np.asarray(fd), rtol=0, atol=1e-6 * scale)


@pytest.mark.slow  # 98 s of compiling (the reverse adjoint at tight tolerances); the fast tier's
# reverse mode: test_sensitivity.py::test_random_walkers_give_finite_metrics_and_gradients_and_a_flag
def test_reverse_jacobian_matches_forward(walking_points):
    q, p = walking_points[0]
    jac_fwd = jax.jacfwd(lambda q: tc.poincare_map(q, p, FORWARD_1E14)[0])(q)
    jac_rev = jax.jacrev(lambda q: tc.poincare_map(q, p, REVERSE_1E14)[0])(q)
    np.testing.assert_allclose(np.asarray(jac_rev), np.asarray(jac_fwd), rtol=0, atol=1e-8)


def test_gradient_of_step_time_includes_moving_events(walking_points):
    # The step time is a sum of event times; its derivative exists only through them.
    q, p = walking_points[0]

    def step_time(q):
        return tc.poincare_map(q, p, FORWARD)[1].step_time

    grad = jacobians(q, p)[0][1]
    fd = central_difference(lambda q: jnp.atleast_1d(step_time(q)), q)[0]
    np.testing.assert_allclose(np.asarray(grad), np.asarray(fd), rtol=0, atol=1e-6 * float(jnp.max(jnp.abs(fd))))
    assert float(jnp.max(jnp.abs(grad))) > 0.01


def test_map_has_rank_exactly_two(walking_points):
    # The swing leg's velocity is forgotten at impact (one zero singular value), and only that.
    q, p = walking_points[0]
    jac = jacobians(q, p)[0][0]
    singular = np.linalg.svd(np.asarray(jac), compute_uv=False)
    assert singular[2] < 1e-8 * singular[0] and singular[1] > 1e-3 * singular[0]


def test_derivative_with_respect_to_parameters_matches_finite_differences(walking_points):
    # d q_next / d (trig, r0, k): the pushoff start and every later event move with them.
    q, p = walking_points[0]

    def step(theta):
        return tc.poincare_map(q, with_theta(p, theta), FORWARD)[0]

    jac = jacobians(q, p)[1][0]
    fd = central_difference(step, theta_of(p), h=[1e-4, 1e-5, 1e-2])
    for j in range(3):  # column by column: the parameters have different units
        np.testing.assert_allclose(
            np.asarray(jac[:, j]), np.asarray(fd[:, j]), rtol=0, atol=1e-6 * float(jnp.max(jnp.abs(fd[:, j])))
        )
