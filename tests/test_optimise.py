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
from tcaacg_jax.analysis.optimisation import OptimiseSettings, OptStatus, evaluate, optimise, walks
from tcaacg_jax.cli import main

R0 = 0.11  # [m], k = 100 N/m: the walking range of trig is about [-0.42, -0.15] (atlas)
CAP = 0.068  # mCoT cap: binding (the unconstrained fastest gait, p2, has mCoT 0.0682)
P2_Q = [1.30770182, 0.55011335, 0.75107535]  # p2's fixed point (trig = -0.25)
# A poor start: the early-trigger end of the walking range (V 0.967 m/s, mCoT 0.0721 > CAP).
# (trig = 0.1, suggested in issue 5, has no gait at r0 = 0.11: the toe takes off, flight.)
POOR_TRIG, POOR_Q = -0.15, [1.17494845, 0.53216002, 0.71577509]
SCAN_STEP = 0.02  # [rad]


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
