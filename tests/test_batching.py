"""vmap over states and parameters together: the same results as single calls, and a point
that fails (or is not even a state) changes nothing for the others."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import P2
from hypothesis import given, settings
from hypothesis import strategies as st
from test_reference import POOL

import tcaacg_jax as tc


@pytest.fixture(scope="module")
def batch(p2_gait):
    """POOL walkers around p2 (r0, trig, k varied), all started near the p2 gait."""
    rng = np.random.default_rng(11)
    p = tc.Params(
        k=P2["k"] + rng.uniform(-10, 10, POOL),
        r0=P2["r0"] + rng.uniform(-0.01, 0.01, POOL),
        trig=P2["trig"] + rng.uniform(-0.1, 0.1, POOL),
    )
    q = np.asarray(p2_gait.q) + rng.normal(0, [0.02, 0.005, 0.1], (POOL, 3))
    return jnp.asarray(q), p


def test_vmapped_map_equals_single_calls(batch):
    q, p = batch
    q_next, info = tc.map_batch(q, p)
    status = np.asarray(info.status)
    assert (status == 0).sum() > 100 and (status != 0).sum() > 10  # both kinds are in the batch
    # XLA vectorises differently for different batch sizes; a last-bit difference can add an
    # adaptive step, so results agree to the solver's accuracy (rtol 1e-10 gives ~1e-9 over a
    # step: seen up to 5e-9), not bit for bit. Statuses agree exactly.
    for i in range(POOL):
        qi, ii = tc.poincare_map(q[i], p[i])
        assert int(ii.status) == status[i]
        np.testing.assert_allclose(np.asarray(qi), np.asarray(q_next[i]), rtol=0, atol=1e-8)
        assert float(ii.step_time) == pytest.approx(float(info.step_time[i]), abs=1e-8)


def test_failing_member_leaves_the_others_unchanged(batch):
    q, p = batch
    ref_q, ref_info = tc.map_batch(q, p)
    bad = q.at[0].set(jnp.array([jnp.nan, 0.5, 0.0])).at[1].set(jnp.array([-5.0, 0.6, 0.0]))
    bad = bad.at[2].set(jnp.array([1.3, 0.1, 0.7]))  # theta_n below the section
    out_q, out_info = tc.map_batch(bad, p)
    assert [int(s) for s in out_info.status[:3]] == [tc.Status.NONFINITE, tc.Status.FALL_BACK, tc.Status.INVALID_STATE]
    assert np.all(np.isfinite(np.asarray(out_q)))  # finite placeholders, even for the NaN input row
    for name in ("step_time", "speed", "mcot", "impact_loss"):
        assert np.all(np.isfinite(np.asarray(getattr(out_info, name))))
    np.testing.assert_array_equal(np.asarray(out_q[3:]), np.asarray(ref_q[3:]))
    np.testing.assert_array_equal(np.asarray(out_info.status[3:]), np.asarray(ref_info.status[3:]))


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_random_states_and_walkers_give_a_code_and_finite_numbers(seed, batch):
    """POOL random (state, walker) pairs, one compiled program: a quarter near the p2 gait, a
    quarter anywhere in a wide box, a quarter with NaN, inf or huge components, and the rest
    off the Poincare section; walkers over the valid ranges. Every member gets a status code,
    and every number that comes back is finite (a failed member's placeholders included); a
    member that walks forward lands on the section."""
    rng = np.random.default_rng(seed)
    q0, _ = batch
    quarter = len(q0) // 4
    near = np.asarray(q0[:quarter])
    wide = rng.uniform([-10, -1.5, -30], [10, 1.5, 30], (quarter, 3))
    special = rng.choice([np.nan, np.inf, -np.inf, 1e6, 0.0], (quarter, 3))
    off = np.column_stack(
        [
            rng.uniform(-3, 3, len(q0) - 3 * quarter),
            rng.uniform(-1.5, 0.05, len(q0) - 3 * quarter),
            rng.uniform(-3, 3, len(q0) - 3 * quarter),
        ]
    )
    q = jnp.asarray(np.concatenate([near, wide, special, off]))
    p = tc.Params(
        k=rng.uniform(1.0, 1000.0, len(q0)),
        r0=rng.uniform(0.0, 0.3, len(q0)),
        trig=rng.uniform(-np.pi / 2, np.pi / 2, len(q0)),
        slope=rng.uniform(-0.1, 0.1, len(q0)),
    )
    q_next, info = tc.map_batch(q, p)
    status = np.asarray(info.status)
    assert np.all((status >= 0) & (status < len(tc.STATUS_NAMES)))
    assert np.all(np.isfinite(np.asarray(q_next)))
    for name in ("step_length", "step_time", "speed", "impact_loss", "stop_loss", "energy_in", "mcot", "strike_time"):
        assert np.all(np.isfinite(np.asarray(getattr(info, name)))), name
    # A step that ends OK but backwards (step length d < 0, seen from strong early pushoffs
    # uphill; the scipy model agrees) lands off the section, and the next step is invalid_state.
    walked = (status == tc.Status.OK) & (np.asarray(info.step_length) > 0)
    theta_n = np.asarray(q_next)[walked, 1]
    assert np.all((theta_n > 0) & (theta_n < np.pi / 2))
    rows = slice(2 * quarter, 3 * quarter)  # the NaN, inf or huge ones
    nonfinite = ~np.all(np.isfinite(np.asarray(q)[rows]), axis=1)
    assert np.all(status[rows][nonfinite] != tc.Status.OK)


def test_no_nan_in_gradients_of_good_members(p2_gait, p2):
    qs = jnp.stack([p2_gait.q, jnp.array([-5.0, 0.6, 0.0]), p2_gait.q + 0.001])
    params = tc.Params(k=np.full(3, 100.0), r0=0.11, trig=-0.25)

    def total_speed(qs):
        _, info = jax.vmap(lambda q, p: tc.poincare_map(q, p))(qs, params)
        return jnp.sum(info.speed)

    grad = jax.jacfwd(total_speed)(qs)
    assert np.all(np.isfinite(np.asarray(grad)))
    np.testing.assert_array_equal(np.asarray(grad[1]), 0.0)  # the failing member's placeholder
    assert np.all(np.asarray(grad[0]) != 0.0)


def test_simulate_equals_repeated_map(p2, p2_gait):
    q0 = p2_gait.q + jnp.array([0.01, 0.0, 0.0])
    qs, infos = tc.simulate(q0, p2, 5)
    q = q0
    for i in range(5):
        q, info = tc.poincare_map(q, p2)
        np.testing.assert_allclose(np.asarray(qs[i + 1]), np.asarray(q), atol=1e-12)
        assert int(infos.status[i]) == int(info.status)
    assert np.max(np.abs(np.asarray(qs[-1] - p2_gait.q))) < 0.01  # walking back onto the gait
