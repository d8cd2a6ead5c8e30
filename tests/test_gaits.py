"""Fixed points of G^P and the attractor search: Newton's convergence, period-2 orbits, and the
simplest walking model's period doubling (Garcia et al. 1998). The attractor searches compile
programs of their own for minutes each: slow tier."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import GARCIA, GARCIA_START, WALKERS
from hypothesis import given, settings
from hypothesis import strategies as st

import tcaacg_jax as tc


def garcia_at(slope):
    return tc.Params(**{**GARCIA, "slope": slope})


@pytest.fixture(scope="module")
def garcia_branch():
    """Period-1 fixed points of the simplest walker from gamma = 0.009 to 0.017 by continuation."""
    slopes = np.round(np.arange(0.009, 0.0171, 0.001), 4)
    q, out = jnp.asarray(GARCIA_START), {}
    for slope in slopes:
        fp = tc.fixed_point(q, garcia_at(slope))
        assert bool(fp.converged), slope
        out[float(slope)] = fp
        q = fp.q
    return out


def test_newton_converges_quadratically(p2, p2_gait):
    # One Newton step from q* + d leaves a residual ~ |d|^2: ten times closer, a hundred times smaller.
    direction = jnp.array([1.0, 0.2, -3.0])
    after = [float(tc.fixed_point(p2_gait.q + h * direction, p2, max_iter=1, tol=0.0).residual) for h in (1e-3, 1e-4)]
    assert after[0] < 1e-4
    assert after[0] / after[1] > 50  # quadratic (100), not linear (10)


@pytest.mark.slow  # each compiles an attractor search of its own: minutes
def test_attractor_recovers_the_p2_gait(p2, p2_gait):
    a = tc.attractor(jnp.array([1.30, 0.55, 0.75]), p2)
    assert int(a.status) == tc.Status.OK and int(a.period) == 1
    np.testing.assert_allclose(np.asarray(a.q), np.asarray(p2_gait.q), atol=1e-8)
    assert float(a.max_abs_eig) == pytest.approx(float(p2_gait.max_abs_eig), abs=1e-6)
    _, info = tc.poincare_map(a.q, p2)
    assert float(a.speed) == pytest.approx(float(info.speed), rel=1e-9)
    assert int(a.pushoff_class) == tc.PushoffClass.EXT


@pytest.mark.slow  # the attractor search compiled by the test above
def test_a_walk_that_settles_slowly_walks_on_to_its_period_two_gait():
    # In the period-doubling band at r0 = 0.067 Newton's period-1 point is a saddle (|lambda|
    # 1.03) and the stable period-2 gait (|lambda| 0.885) attracts slowly: the walks from
    # either side of the saddle have not settled to 1e-4 within 120 steps (the paper-grid
    # atlas left such points aperiodic), and settle when they walk on from where they stopped.
    p = tc.Params(k=100.0, r0=0.067, trig=-0.54)
    q0 = jnp.array([0.81048457, 0.40979886, 0.61962846])  # where the atlas's walk stopped
    saddle = tc.fixed_point(q0, p)
    assert bool(saddle.converged) and float(saddle.max_abs_eig) == pytest.approx(1.028, abs=1e-3)
    a = tc.attractor(q0, p)
    assert int(a.status) == tc.Status.OK and int(a.period) == 2
    assert float(a.max_abs_eig) == pytest.approx(0.885, abs=1e-3)
    q2, _ = tc.return_map(a.q, p, 2)
    assert float(jnp.max(jnp.abs(q2 - a.q))) <= 1e-9
    # Its eigenvalues are those of the polished orbit, as Newton on G^2 gives them, not of the
    # walk's last states (settled to 1e-4 only: |lambda| was 2.5e-4 off here).
    assert float(a.max_abs_eig) == pytest.approx(float(tc.fixed_point(a.q, p, 2).max_abs_eig), abs=1e-6)


@pytest.mark.slow  # each compiles an attractor search of its own: minutes
def test_period_two_orbit_is_a_fixed_point_of_G2_not_G(garcia_branch):
    p = garcia_at(0.016)
    a = tc.attractor(garcia_branch[0.016].q + jnp.array([1e-4, 0.0, 0.0]), p, n_iter=300)
    assert int(a.status) == tc.Status.OK and int(a.period) == 2
    q2, _ = tc.return_map(a.q, p, 2)
    q1, _ = tc.return_map(a.q, p, 1)
    assert float(jnp.max(jnp.abs(q2 - a.q))) <= 1e-9
    assert float(jnp.max(jnp.abs(q1 - a.q))) > 1e-3
    assert float(a.max_abs_eig) < 1  # the period-2 orbit is stable ...
    assert float(garcia_branch[0.016].max_abs_eig) > 1  # ... the period-1 one it came from is not


def test_period_doubling_of_the_simplest_walker_near_0_0151(garcia_branch):
    # lambda_max of the period-1 gait crosses -1 between two slopes; interpolate the crossing.
    slopes = sorted(garcia_branch)
    lam = [float(np.min(np.real(np.asarray(garcia_branch[s].eigenvalues)))) for s in slopes]
    i = next(i for i in range(len(lam) - 1) if lam[i] > -1 >= lam[i + 1])
    crossing = slopes[i] + (slopes[i + 1] - slopes[i]) * (lam[i] + 1) / (lam[i] - lam[i + 1])
    assert crossing == pytest.approx(0.0151, abs=0.0005)


def test_jacobian_of_G2_matches_finite_differences(garcia_branch):
    p, q = garcia_at(0.016), garcia_branch[0.016].q
    config = tc.SolverConfig(rtol=1e-13, atol=1e-14, event_tol=1e-14)
    g2 = jax.jit(lambda q: tc.return_map(q, p, 2, config)[0])
    jac = np.asarray(jax.jacfwd(lambda q: tc.return_map(q, p, 2, config)[0])(q))
    h = 1e-4
    fd = np.stack(
        [
            (-g2(q + 2 * e) + 8 * g2(q + e) - 8 * g2(q - e) + g2(q - 2 * e)) / (12 * h)
            for e in (jnp.zeros(3).at[j].set(h) for j in range(3))
        ],
        axis=1,
    )
    np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-6 * np.max(np.abs(fd)))


@pytest.mark.slow  # two programs of their own
def test_orbit_steps_with_a_traced_period_take_the_steps_of_the_static_one(garcia_branch):
    """The atlas's tracking runs one program for every period: ``orbit_steps`` with ``length``
    takes a traced period and gives the static period's steps, the rows past it zero."""
    from tcaacg_jax.analysis.gait import orbit_steps

    p = garcia_at(0.016)
    q = garcia_branch[0.016].q + jnp.array([1e-4, 0.0, 0.0])
    static = jax.jit(lambda q: orbit_steps(q, p, 2))(q)
    traced = jax.jit(lambda q, period: orbit_steps(q, p, period, length=8))(q, 2)
    np.testing.assert_array_equal(np.asarray(traced[0]), np.asarray(static[0]))
    assert int(traced[1]) == int(static[1]) == tc.Status.OK
    np.testing.assert_array_equal(np.asarray(traced[2])[:2], np.asarray(static[2]))
    np.testing.assert_array_equal(np.asarray(traced[3].speed)[:2], np.asarray(static[3].speed))
    assert np.all(np.asarray(traced[2])[2:] == 0) and np.all(np.asarray(traced[3].speed)[2:] == 0)


@pytest.mark.slow  # each compiles an attractor search of its own: minutes
def test_attractor_batch_flags_walkers_that_do_not_settle(garcia_branch):
    slopes = np.array([0.009, 0.016, 0.019, 0.009])
    qs = jnp.stack(
        [garcia_branch[0.009].q, garcia_branch[0.016].q + 1e-4, garcia_branch[0.016].q, jnp.array([-1.0, 0.2, 0.0])]
    )
    a = tc.attractors_batch(qs, tc.Params(**{**GARCIA, "slope": slopes}), 300)
    assert [int(s) for s in a.status] == [tc.Status.OK, tc.Status.OK, tc.Status.APERIODIC, tc.Status.FALL_BACK]
    assert [int(x) for x in a.period] == [1, 2, 0, 0]
    assert np.all(np.isfinite(np.asarray(a.q)))


@pytest.mark.slow  # the walks compiled by the test above, and a Newton program of its own (newton_iter 0)
def test_walks_of_periods_one_and_two_in_one_block_each_get_their_own_eigenvalues(garcia_branch):
    # No Newton (newton_iter 0), so both walk in one vmapped block: DG^P is the product of
    # the Jacobians at the walk's last 8 states, masked to each walker's own P.
    slopes = np.array([0.009, 0.016])
    qs = jnp.stack([garcia_branch[0.009].q + 1e-3, garcia_branch[0.016].q + 1e-4])
    a = tc.attractors_batch(qs, tc.Params(**{**GARCIA, "slope": slopes}), 300, newton_iter=0)
    assert [int(x) for x in a.period] == [1, 2]
    assert float(a.max_abs_eig[0]) == pytest.approx(float(garcia_branch[0.009].max_abs_eig), abs=1e-6)
    period_two = tc.fixed_point(a.q[1], garcia_at(0.016), 2)
    assert float(a.max_abs_eig[1]) == pytest.approx(float(period_two.max_abs_eig), abs=1e-6)


@settings(max_examples=25, deadline=None)
@given(
    **WALKERS,
    slope=st.floats(-0.05, 0.05),
    rate=st.floats(0.0, 3.0),
    above=st.floats(0.0, 0.5),
    swing=st.floats(-4.0, 4.0),
)
def test_newton_from_random_states_and_walkers_is_finite_or_flagged(trig, r0, k, slope, rate, above, swing):
    """Newton (period 1, the default settings: the compiled program of p2's gait) from states
    anywhere on the section, for walkers over the valid ranges: a status code, a finite state,
    a residual that is finite or inf (a failing step), and ``converged`` only for a walking orbit
    within tol, whose eigenvalues are then finite."""
    p = tc.Params(k=k, r0=r0, trig=trig, slope=slope)
    q0 = jnp.array([rate, float(np.arccos(1.0 / (1.0 + r0))) + above, swing])
    fp = tc.fixed_point(q0, p)
    assert 0 <= int(fp.status) < len(tc.STATUS_NAMES)
    assert np.all(np.isfinite(np.asarray(fp.q))) and 0 <= int(fp.iterations) <= 30
    residual = float(fp.residual)
    assert np.isfinite(residual) or (residual == np.inf and int(fp.status) != tc.Status.OK)
    if bool(fp.converged):
        assert int(fp.status) == tc.Status.OK and residual <= 1e-9
        assert np.all(np.isfinite(np.asarray(fp.eigenvalues)))
