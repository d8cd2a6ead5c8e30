"""Exact checks any correct implementation passes (docs/model.md, "Exact checks the tests use"), and the
published simplest-walking-model gait (Garcia et al. 1998)."""

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import P2, params_dict
from reference_scipy import reference_step

import tcaacg_jax as tc
from tcaacg_jax.model.liftoff import stance_start


@pytest.fixture(scope="module")
def p2_stride(p2, p2_gait):
    return tc.stride(np.asarray(p2_gait.q), p2)


def test_each_continuous_phase_conserves_its_energy(p2_stride):
    s = p2_stride
    assert set(np.unique(s.phase)) == {0, 1, 2}  # SS, SSP and DS all occur at p2
    for phase in (0, 1, 2):
        e = s.energy[s.phase == phase]
        assert np.max(np.abs(e - e[0])) / abs(e[0]) <= 1e-9


def test_energy_put_in_equals_impact_loss_at_a_period_1_gait(p2, p2_gait):
    _, info = tc.poincare_map(p2_gait.q, p2)
    energy_in = 0.5 * P2["k"] * P2["r0"] ** 2
    assert float(info.energy_in) == pytest.approx(energy_in, rel=1e-15)
    assert float(info.stop_loss) == 0.0
    assert abs(float(info.impact_loss) - energy_in) / energy_in <= 1e-8


def test_the_fixed_point_carries_the_step_it_was_evaluated_with(p2, p2_gait):
    """``FixedPoint.orbit``: the states and StepInfos of Newton's evaluation at q, what
    ``find_gait`` measures the gait by (no second program)."""
    states, infos = p2_gait.orbit
    q_next, info = tc.poincare_map(p2_gait.q, p2)
    assert states.shape == (1, 3) and np.array_equal(states[0], p2_gait.q)
    assert int(infos.status[0]) == tc.Status.OK and int(infos.pushoff_class[0]) == int(info.pushoff_class)
    # Two compiled programs (the map, and its forward-mode derivative's primal): the solver's
    # accept/reject decisions may round differently, so they agree to its tolerance (1e-10 seen).
    for name in ("speed", "mcot", "step_length", "step_time", "impact_loss"):
        np.testing.assert_allclose(getattr(infos, name)[0], getattr(info, name), rtol=1e-8, err_msg=name)
    np.testing.assert_allclose(q_next, p2_gait.q, atol=1e-9)


def test_step_energy_balance_holds_away_from_the_gait(p2, p2_gait):
    # hip energy at the next liftoff - at this one = energy in - impact loss - stop loss
    q = p2_gait.q + jnp.array([0.002, 0.0, 0.05])
    q_next, info = tc.poincare_map(q, p2)
    assert int(info.status) == tc.Status.OK

    def hip(q):
        y0, _ = stance_start(q, p2)
        return float(tc.hip_energy(y0[0], y0[1], p2.l, p2))

    change = hip(q_next) - hip(q)
    budget = float(info.energy_in - info.impact_loss - info.stop_loss)
    assert abs(change - budget) <= 1e-9 * hip(q)  # relative to the hip's energy (~10 J)


def test_post_collision_pushoff_velocity_is_eq3(p2):
    # trig = -0.5: the spring is never enabled in single support, so it is released at the
    # collision from r = r' = 0 (post-collision pushoff).
    p = p2.replace(trig=-0.5, r0=0.06)
    fp = tc.fixed_point(jnp.array([0.9, 0.4, 0.6]), p)
    assert bool(fp.converged)
    _, info = tc.poincare_map(fp.q, p)
    assert int(info.pushoff_class) == tc.PushoffClass.NONE
    from tcaacg_jax.hybrid.poincare import step

    _, _, record = step(fp.q, p, tc.SolverConfig())
    y = record.strike_state
    assert float(y[2]) == 0.0 and float(y[3]) == 0.0
    hit = tc.heel_strike(y, p, extending=jnp.asarray(False))
    expected = tc.post_collision_spring_rate(1.0, y[1], y[0] - y[4])
    assert float(hit.dr) > 0
    assert float(hit.dr) == pytest.approx(float(expected), rel=1e-12)


def test_pushoff_at_a_trigger_just_before_f_p_falls_below_f_i_is_not_missed():
    # At r0 0.091 m, trig 0.17 rad, F_p > F_i from liftoff until 0.133 s and the trigger enables
    # the spring at 0.107 s, so pushoff starts at the trigger (docs/model.md, "Phases" 2): a
    # brief extension, back to the stop (5.6e-6 J lost). The pushoff guard alone is negative
    # only on that 26 ms window, which one solver step can span; states 1e-6 apart then pushed
    # at the trigger or only at 0.58 s, the map jumping by 6e-6 rad/s between them, and both
    # sides held a stable fixed point (these two, 2.0e-4 apart). The trigger is now watched.
    p = tc.Params(k=100.0, r0=0.091, trig=0.17)
    a, b = np.array([1.04208923, 0.48699451, 0.69528387]), np.array([1.04188541, 0.4870235, 0.69509237])
    residuals = []
    for t in np.linspace(0.0, 1.0, 9):
        q = a + t * (b - a)
        q_next, info = tc.poincare_map(jnp.asarray(q), p)
        assert int(info.status) == tc.Status.OK
        assert 0.1070 < float(info.pushoff_time) < 0.1072 and float(info.stop_loss) > 5e-6
        residuals.append(np.asarray(q_next) - q)
    # One smooth branch: no jump in G(q) - q along the segment (second differences ~1e-8 here;
    # the jump was 6e-6).
    residuals = np.array(residuals)
    np.testing.assert_allclose(np.diff(residuals, 2, axis=0), 0.0, atol=1e-7)


def test_simplest_walking_model_matches_garcia_1998(garcia_gait):
    # r0 = 0: liftoff is heel strike; Garcia's stance angle is -theta_s = theta_n, his rate -theta_s'.
    q = np.asarray(garcia_gait.q)
    assert q[1] == pytest.approx(0.20031090049483, abs=1e-8)
    assert -q[0] == pytest.approx(-0.19983247291764, abs=1e-8)
    assert q[1] == pytest.approx(0.2003, abs=5e-5) and -q[0] == pytest.approx(-0.1998, abs=5e-5)  # 4 digits
    eig = np.sort_complex(np.asarray(garcia_gait.eigenvalues))
    nonzero = eig[np.abs(eig) > 1e-6]
    # Garcia et al. give the eigenvalues to four digits: -0.1901 +- 0.5576i.
    np.testing.assert_allclose(np.sort_complex(nonzero), [-0.1901 - 0.5576j, -0.1901 + 0.5576j], atol=5e-5)
    assert np.min(np.abs(eig)) < 1e-9  # the swing leg's velocity is forgotten at impact


def test_simplest_walking_model_step_time_equals_the_scipy_models_and_swing_rate(garcia, garcia_gait):
    _, info = tc.poincare_map(garcia_gait.q, garcia)
    reference = reference_step(np.asarray(garcia_gait.q), params_dict(garcia))
    assert reference["status"] == "ok"
    assert float(info.step_time) == pytest.approx(reference["step_time"], rel=1e-9)
    assert float(info.step_time) == pytest.approx(3.88246, abs=5e-6)  # the README's figure
    # Garcia's swing rate just after heel strike, phi' = (1 - cos 2 theta) theta', in his frame:
    # theta_G = -theta_s, phi_G = theta_G + theta_n (the inter-leg angle).
    theta, rate_g = float(garcia_gait.q[1]), -float(garcia_gait.q[0])
    phi_rate_g = rate_g + float(garcia_gait.q[2])
    assert phi_rate_g == pytest.approx((1 - np.cos(2 * theta)) * rate_g, rel=1e-9)


def test_impulsive_pushoff_gait_balances_energy():
    p = tc.Params(mode="impulsive", energy=0.605)
    fp = tc.fixed_point(jnp.array([1.88, 0.529, 0.923]), p)
    assert bool(fp.converged)
    _, info = tc.poincare_map(fp.q, p)
    assert abs(float(info.impact_loss) - 0.605) / 0.605 <= 1e-8
    assert int(info.pushoff_class) == tc.PushoffClass.NONE


@pytest.mark.parametrize("gap", [1e-13, -1e-13, 0.0])
def test_a_strike_with_the_legs_together_is_a_stall_whatever_the_rounding(gap):
    """With rigid legs v- = l theta_s' u'(theta_s), so v- . u_f = l theta_s' sin(theta_n - theta_s):
    zero when the legs are together, where rounding alone would set its sign. Within 1e-9 |v-|
    it is a stall on both sides, and in the scipy model too; a real gap of 1e-3 rad strikes."""
    from tcaacg_jax.model.heel_strike import heel_strike

    p = tc.Params(mode="passive", b=0.7, slope=0.01)
    theta, rate = 0.21, 0.7
    together = jnp.array([theta, rate, 0.0, 0.0, theta + gap, -1.8])
    assert bool(heel_strike(together, p, jnp.asarray(False)).stall)
    apart = together.at[4].set(theta - 1e-3)  # v- . u_f = -1e-3 l theta_s' < 0: the foot approaches
    assert not bool(heel_strike(apart, p, jnp.asarray(False)).stall)
