"""Gradient-based design (``analysis/optimisation.py``): from a poor start the optimiser reaches the
fastest gait that meets an mCoT cap, at least as fast as every gait of a brute-force scan
that meets it; a start without a gait and a cap no gait meets end with a clear status; and
``tcaacg optimise`` prints the same optimum.

Compile time dominates: every call here solves one problem (B = 1) over trig alone with the
default solver settings, so the optimiser, the scan and the command line share one compiled
evaluation (about 1 min on 2 cores); everything else takes a few seconds."""

import json

import jax.numpy as jnp
import numpy as np
import pytest

import tcaacg_jax as tc
from tcaacg_jax.analysis import optimisation
from tcaacg_jax.analysis.optimisation import OptimiseSettings, OptStatus, evaluate, optimise, walks
from tcaacg_jax.cli import main

R0 = 0.11  # [m], k = 100 N/m: the walking range of trig is about [-0.42, -0.15] (atlas)
CAP = 0.068  # mCoT cap: binding (the unconstrained fastest gait, p2, has mCoT 0.0682)
P2_Q = [1.30770182, 0.55011335, 0.75107535]  # p2's fixed point (trig = -0.25)
# A poor start: the early-trigger end of the walking range (V 0.967 m/s, mCoT 0.0721 > CAP).
# (trig = 0.1, suggested in issue 5, has no gait at r0 = 0.11: the toe takes off, flight.)
POOR_TRIG, POOR_Q = -0.15, [1.17494845, 0.53216002, 0.71577509]
SCAN_STEP = 0.02  # [rad]
V_MIN = 1.04  # [m/s] least speed: binding (the cheapest gait, trig -0.29, walks at 1.030 m/s)


def walker(trig, r0=R0):
    return tc.Params(r0=jnp.array([r0]), trig=jnp.array([trig]))


def speed_for_cap(trig, q, cap=CAP):
    return optimise(walker(trig), q, "speed", cap, ("trig",))


def walks_at_optimum(res):
    m = res.metrics
    return bool(m.converged[0]) and int(m.status[0]) == tc.Status.OK and m.max_abs_eig[0] < 1


@pytest.fixture(scope="module")
def scan():
    """``gait_metrics`` at 14 values of trig, -0.41 to -0.15 every 0.02, by continuation from
    p2 up and down, each walking: ``(trig, speed, mcot, max_abs_eig)`` sorted by trig."""
    rows = []
    for values in (-0.25 + SCAN_STEP * np.arange(6), -0.27 - SCAN_STEP * np.arange(8)):
        q = np.array(P2_Q)
        for trig in values:
            ev = evaluate(walker(trig), [[trig]], q[None], ("trig",))
            assert walks(ev)[0]
            m = ev.metrics
            rows.append((trig, m.speed[0], m.mcot[0], m.max_abs_eig[0]))
            q = m.q[0]
    return tuple(np.array(c) for c in zip(*sorted(rows)))


@pytest.fixture(scope="module")
def poor_start():
    return speed_for_cap(POOR_TRIG, POOR_Q)


@pytest.mark.slow
def test_speed_under_a_cost_cap_from_a_poor_start_beats_every_scanned_gait_that_meets_the_cap(poor_start, scan):
    res = poor_start
    assert res.status[0] == OptStatus.CONVERGED
    trig, speed, mcot, eig = (
        float(res.theta[0, 0]),
        res.metrics.speed[0],
        res.metrics.mcot[0],
        res.metrics.max_abs_eig[0],
    )
    # The constraints hold (to feas_tol) and the gait is stable with the margin.
    assert mcot <= CAP * (1 + OptimiseSettings().feas_tol) and eig <= 0.95 and bool(res.metrics.converged[0])
    # At least as fast as every scanned gait that meets the cap (all are stable enough) ...
    s_trig, s_speed, s_mcot, s_eig = scan
    feasible = (s_mcot <= CAP) & (s_eig <= 0.95)
    assert speed >= s_speed[feasible].max()
    # ... and between the best of them and its infeasible neighbour: the cap is active and
    # the optimum is where mCoT = CAP, on the fast side of the cheapest gait.
    best = np.flatnonzero(feasible)[np.argmax(s_speed[feasible])]
    assert s_trig[best] < trig < s_trig[best + 1] and s_mcot[best + 1] > CAP
    assert mcot == pytest.approx(CAP, rel=OptimiseSettings().feas_tol) and res.multipliers[0, 0] > 0
    assert res.evaluations[0] < 120


@pytest.mark.slow
def test_start_without_a_gait_ends_as_no_gait_after_one_evaluation():
    # r0 = 0.01: far too little energy per step to walk (Newton from p2's fixed point fails).
    res = optimise(walker(-0.25, r0=0.01), P2_Q, "speed", CAP, ("trig",))
    assert res.status[0] == OptStatus.NO_GAIT and res.evaluations[0] == 1
    assert res.theta[0, 0] == -0.25 and float(res.params.r0[0]) == 0.01
    out = res.as_dicts()[0]
    assert out["status"] == "no_gait" and out["constraints"] == [None, None]
    assert np.all(np.isfinite([out["speed"], out["mcot"], out["max_abs_eig"], *out["fixed_point"]]))


@pytest.mark.slow
def test_cost_cap_no_gait_meets_ends_as_infeasible_at_the_cheapest_gait(scan):
    res = speed_for_cap(POOR_TRIG, POOR_Q, cap=0.001)
    assert res.status[0] == OptStatus.INFEASIBLE
    assert np.all(np.isfinite(res.theta)) and np.all(np.isfinite(res.constraints))
    assert walks_at_optimum(res) and res.constraints[0, 0] > 0
    # Minimising the violation finds the least mCoT over trig: no scanned gait is cheaper.
    assert res.metrics.mcot[0] <= scan[2].min() + 1e-7


@pytest.mark.slow
def test_optimise_command_prints_the_same_optimum(capsys, poor_start):
    q0 = ",".join(str(x) for x in POOR_Q)
    argv = [
        "optimise",
        "--objective",
        "speed",
        "--max-mcot",
        str(CAP),
        "--vary",
        "trig",
        "--r0",
        str(R0),
        "--trig",
        str(POOR_TRIG),
        "--q0",
        q0,
    ]
    assert main(argv + ["--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "converged" and out["evaluations"] == int(poor_start.evaluations[0])
    assert out["optimum"]["trig"] == pytest.approx(float(poor_start.theta[0, 0]), abs=1e-12)
    assert out["mcot"] == pytest.approx(float(poor_start.metrics.mcot[0]), abs=1e-12)


@pytest.mark.slow
def test_a_budget_too_small_to_converge_ends_as_max_evals_with_finite_numbers():
    # From p2 with a cap it meets (mCoT 0.0682 <= 0.07): feasible all along, but 3 evaluations
    # are not enough to locate the fastest gait (the default budget needs about 18, below).
    small = optimise(walker(-0.25), P2_Q, "speed", 0.07, ("trig",), settings=OptimiseSettings(max_evals=3))
    assert small.status[0] == OptStatus.MAX_EVALS and small.evaluations[0] == 3
    assert walks_at_optimum(small) and np.all(small.constraints[0] <= OptimiseSettings().feas_tol)
    assert small.as_dicts()[0]["status"] == "max_evals"
    numbers = (small.theta, small.constraints, small.multipliers, small.kkt, small.metrics.q, small.metrics.speed)
    assert all(np.all(np.isfinite(x)) for x in numbers)
    full = optimise(walker(-0.25), P2_Q, "speed", 0.07, ("trig",))
    assert full.status[0] == OptStatus.CONVERGED and full.evaluations[0] > 3
    assert small.metrics.speed[0] < full.metrics.speed[0]
    # The same budget from the poor start, which violates the cap (mCoT 0.0721 > CAP): infeasible.
    poor = optimise(walker(POOR_TRIG), POOR_Q, "speed", CAP, ("trig",), settings=OptimiseSettings(max_evals=3))
    assert poor.status[0] == OptStatus.INFEASIBLE and poor.evaluations[0] == 3
    assert np.all(np.isfinite(poor.theta)) and poor.constraints[0, 0] > 0


@pytest.mark.slow
def test_least_cost_for_a_speed_bound_is_as_cheap_as_every_scanned_gait_that_meets_it(scan):
    # Minimise mCoT subject to V >= V_MIN, from the poor start (V 0.967 < V_MIN: infeasible).
    res = optimise(walker(POOR_TRIG), POOR_Q, "mcot", V_MIN, ("trig",))
    assert res.status[0] == OptStatus.CONVERGED and walks_at_optimum(res)
    trig, speed, mcot = float(res.theta[0, 0]), res.metrics.speed[0], res.metrics.mcot[0]
    tol = OptimiseSettings().feas_tol
    assert speed >= V_MIN * (1 - tol) and res.metrics.max_abs_eig[0] <= 0.95
    # At least as cheap as every scanned gait that is fast enough (and stable with the margin) ...
    s_trig, s_speed, s_mcot, s_eig = scan
    feasible = (s_speed >= V_MIN) & (s_eig <= 0.95)
    assert feasible.sum() >= 2 and mcot <= s_mcot[feasible].min()
    # ... and between the cheapest of them and its too slow neighbour (towards the cheapest
    # gait of all, trig -0.29): the bound is active, V = V_MIN there.
    best = np.flatnonzero(feasible)[np.argmin(s_mcot[feasible])]
    assert s_trig[best - 1] < trig < s_trig[best] and s_speed[best - 1] < V_MIN
    assert speed == pytest.approx(V_MIN, rel=tol) and res.multipliers[0, 0] > 0


@pytest.mark.slow
def test_fastest_gait_against_the_edge_of_the_walking_region_ends_as_left_walking_region():
    # At r0 = 0.12 the gait walks for trig from about -0.155 to -0.1994 and speeds up all the way
    # to the late-trigger end, where the gait stops existing (Newton's residual from the
    # neighbouring gait no longer falls: the map jumps there) while still stable (lambda_max 0.88).
    r0, q = 0.12, [1.32238892, 0.56340972, 0.74243497]  # its gait at trig -0.19 (continuation from p2)
    res = optimise(walker(-0.19, r0), q, "speed", np.inf, ("trig",))
    assert res.status[0] == OptStatus.LEFT_WALKING_REGION and res.as_dicts()[0]["status"] == "left_walking_region"
    assert walks_at_optimum(res) and res.metrics.max_abs_eig[0] <= 0.95  # the margin does not bind
    assert np.all(np.isfinite(res.theta)) and np.all(res.constraints[0] < 0)
    trig, speed = float(res.theta[0, 0]), res.metrics.speed[0]
    # A brute-force scan from the start to the early-trigger end: every gait there is slower.
    speeds, q_scan = [], np.array(q)
    for t in np.arange(-0.195, -0.1549, 0.005):
        ev = evaluate(walker(t, r0), [[t]], q_scan[None], ("trig",))
        assert walks(ev)[0], t
        speeds.append(ev.metrics.speed[0])
        q_scan = ev.metrics.q[0]
    assert speed > max(speeds)
    # The optimum is on the edge (to twice xtol in trig, 2e-4 rad): no gait just beyond it,
    # a walking and slower one just inside.
    edge = OptimiseSettings().xtol * 0.9 * 2
    beyond = evaluate(walker(trig - edge, r0), [[trig - edge]], res.metrics.q, ("trig",))
    inside = evaluate(walker(trig + edge, r0), [[trig + edge]], res.metrics.q, ("trig",))
    assert not walks(beyond)[0] and not bool(beyond.metrics.converged[0])
    assert walks(inside)[0] and inside.metrics.speed[0] < speed


@pytest.mark.slow
def test_a_batch_of_two_problems_gives_each_the_answer_it_gets_alone(poor_start):
    # Two starts and two caps in one call (B = 2: one vmapped program, compiled once more):
    # the poor start under CAP, and p2 under a cap it meets, which converges in fewer
    # evaluations (its slot then repeats the other problem's evaluations, discarded).
    starts = tc.Params(r0=jnp.array([R0, R0]), trig=jnp.array([POOR_TRIG, -0.25]))
    both = optimise(starts, [POOR_Q, P2_Q], "speed", [CAP, 0.07], ("trig",))
    alone = (poor_start, speed_for_cap(-0.25, P2_Q, cap=0.07))
    assert alone[0].evaluations[0] != alone[1].evaluations[0]
    for i, one in enumerate(alone):
        # The same path (Rprop reads only the gradients' signs): the same steps and trial points,
        # theta bit for bit (measured). The gaits there are Newton's, each a fixed point to its
        # residual tol 1e-9, reached through other roundings in the batched program: measured,
        # speed, mCoT and q* agree to 5e-10 relative, lambda_max to 1.4e-8, the multipliers to 1.3e-7.
        assert both.status[i] == one.status[0] == OptStatus.CONVERGED
        assert (both.evaluations[i], both.steps[i]) == (one.evaluations[0], one.steps[0])
        np.testing.assert_allclose(both.theta[i], one.theta[0], rtol=0, atol=1e-12)
        for name, rtol in (("speed", 5e-9), ("mcot", 5e-9), ("q", 5e-9), ("max_abs_eig", 1e-7)):
            got, want = getattr(both.metrics, name)[i], getattr(one.metrics, name)[0]
            np.testing.assert_allclose(got, want, rtol=rtol, atol=0, err_msg=name)
        np.testing.assert_allclose(both.multipliers[i], one.multipliers[0], rtol=1e-6, atol=1e-12)


@pytest.mark.slow
def test_optimise_command_exits_1_for_an_infeasible_cap_and_a_start_without_a_gait(capsys):
    q0 = ",".join(str(x) for x in POOR_Q)
    argv = ["optimise", "--objective", "speed", "--max-mcot", "0.001", "--vary", "trig", "--r0", str(R0)]
    assert main(argv + ["--trig", str(POOR_TRIG), "--q0", q0]) == 1
    out = capsys.readouterr().out
    assert out.startswith("infeasible after ") and "map-gradient evaluations" in out
    # r0 = 0.01: no gait at the start (test_start_without_a_gait_ends_as_no_gait_after_one_evaluation).
    argv[-1] = "0.01"
    assert main(argv + ["--trig", "-0.25", "--q0", ",".join(str(x) for x in P2_Q), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "no_gait" and out["evaluations"] == 1


def test_invalid_problems_are_refused_before_any_evaluation(capsys):
    assert main(["optimise", "--objective", "speed", "--vary", "trig,spin"]) == 2
    assert "--vary" in capsys.readouterr().err
    assert main(["optimise", "--objective", "speed", "--min-speed", "1.0"]) == 2
    assert "--min-speed" in capsys.readouterr().err
    with pytest.raises(ValueError, match="outside its bounds"):
        optimise(walker(-0.25), P2_Q, "speed", CAP, ("trig",), bounds={"trig": (-0.4, -0.3)})
    with pytest.raises(ValueError, match="parameter r0"):
        optimise(walker(-0.25), P2_Q, "speed", CAP, ("r0",), bounds={"r0": (-0.1, 0.2)})
    with pytest.raises(ValueError, match="objective"):
        optimise(walker(-0.25), P2_Q, "cost", CAP)


@pytest.mark.slow
def test_a_kkt_point_where_the_gait_is_not_smooth_ends_as_not_smooth(monkeypatch):
    # The smoothness flag is forced off here (``gait_metrics`` flagging a real kink is tested in
    # test_sensitivity.py): the fastest gait at r0 = 0.11 is the same KKT point as ever (trig
    # -0.2461, README), now reported as not_smooth, its one-sided gradient not to be trusted.
    monkeypatch.setattr(optimisation, "_is_smooth", lambda ev, mu_hat: np.zeros(len(mu_hat), bool))
    res = optimise(walker(POOR_TRIG), POOR_Q, "speed", np.inf, ("trig",))
    assert res.status[0] == OptStatus.NOT_SMOOTH and res.as_dicts()[0]["status"] == "not_smooth"
    assert walks_at_optimum(res) and float(res.theta[0, 0]) == pytest.approx(-0.2461, abs=1e-3)
