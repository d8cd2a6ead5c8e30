"""Reverse mode with the default settings (forward-mode solves): ``jax.grad`` and ``jax.vjp`` of
``poincare_map``, ``map_batch`` and ``simulate`` equal forward mode and finite differences, with
respect to the state and the parameters (trig, r0, k)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tcaacg_jax as tc


def five_point(f, x, h):
    """Fourth-order central difference of ``f`` at the scalar ``x``."""
    return (-f(x + 2 * h) + 8 * f(x + h) - 8 * f(x - h) + f(x - 2 * h)) / (12 * h)


def differences(f, args, h=1e-4):
    """Columns of the Jacobian of ``f(*args)`` by ``five_point``, one per scalar input component."""
    cols = []
    for a, arg in enumerate(args):
        arg = np.asarray(arg, np.float64)
        for j in np.ndindex(arg.shape):

            def g(x, a=a, j=j, arg=arg):
                moved = arg.copy()
                moved[j] = x
                return np.asarray(f(*args[:a], moved, *args[a + 1 :]))

            cols.append(five_point(g, float(arg[j]), h * max(1.0, abs(float(arg[j])))))
    return np.stack(cols, axis=-1)


def assert_close_to(reference, value, rtol):
    reference, value = np.asarray(reference), np.asarray(value)
    np.testing.assert_allclose(value, reference, rtol=0, atol=rtol * np.max(np.abs(reference)))


@pytest.mark.slow
def test_grad_and_vjp_of_the_map_equal_forward_mode_and_differences(p2, p2_gait):
    q = np.asarray(p2_gait.q)
    theta = (q, float(p2.trig), float(p2.r0), float(p2.k))

    def step(q, trig, r0, k):  # next state and step time
        q_next, info = tc.poincare_map(q, p2.replace(trig=trig, r0=r0, k=k))
        return jnp.append(q_next, info.step_time)

    forward = np.concatenate([np.reshape(j, (4, -1)) for j in jax.jacfwd(step, argnums=(0, 1, 2, 3))(*theta)], axis=1)
    y, pullback = jax.vjp(step, *theta)
    reverse = np.stack([np.concatenate([np.ravel(c) for c in pullback(e)]) for e in np.eye(len(y))])
    assert_close_to(forward, reverse, 1e-12)
    grad = jax.grad(lambda *a: step(*a)[3], argnums=(0, 1, 2, 3))(*theta)
    assert_close_to(forward[3], np.concatenate([np.ravel(g) for g in grad]), 1e-12)
    assert_close_to(differences(step, theta), forward, 1e-6)
    assert np.all(np.abs(forward[:, 3:]) > 1e-4)  # the parameters do move the step

    # map_batch: the gradient of a batch sum is the sum of each member's rows (to 1e-8: a vmapped
    # solve rounds differently from a single one)
    qs, batch = np.stack([q, q]), tc.Params(k=100.0, r0=np.full(2, 0.11), trig=-0.25)

    def total(qs):
        return jnp.sum(tc.map_batch(qs, batch)[0])

    grad_batch = jax.grad(total)(qs)
    assert_close_to(jax.jacfwd(total)(qs), grad_batch, 1e-12)
    assert_close_to(np.tile(forward[:3, :3].sum(axis=0), (2, 1)), grad_batch, 1e-8)


@pytest.mark.slow
def test_grad_of_a_walk_equals_forward_mode_and_differences(p2, p2_gait):
    q = np.asarray(p2_gait.q) + np.array([0.01, 0.002, -0.05])  # off the fixed point: the walk moves

    def end(q, trig):
        qs, infos = tc.simulate(q, p2.replace(trig=trig), 3)
        return jnp.sum(qs[-1]) + jnp.sum(infos.step_time)

    theta = (q, float(p2.trig))
    forward = np.concatenate([np.ravel(j) for j in jax.jacfwd(end, argnums=(0, 1))(*theta)])
    reverse = np.concatenate([np.ravel(g) for g in jax.grad(end, argnums=(0, 1))(*theta)])
    assert_close_to(forward, reverse, 1e-12)
    assert_close_to(differences(end, theta), forward, 1e-6)
