"""Continuation of gait branches: period doublings of the simplest walker (Garcia et al. 1998)
located and switched, the TC-AACG's period-1 branch along r0 losing and regaining stability,
its period-2 branch equal to the orbit a walk settles to, a fold with its unstable twin, the
same events forward and backward, and the command line."""

import json

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import GARCIA

import tcaacg_jax as tc
from tcaacg_jax.analysis.continuation import ContinuationSettings, continue_branch
from tcaacg_jax.cli import main

R0_LINE = dict(k=100.0, trig=-0.19)


@pytest.fixture(scope="module")
def cascade(garcia_gait):
    """The simplest walker from slope 0.009 to 0.0185: period 1 -> 2 -> 4."""
    p = tc.Params(**GARCIA)
    return continue_branch(
        p, "slope", 0.0185, q0=np.asarray(garcia_gait.q), settings=ContinuationSettings(max_period=4)
    )


@pytest.mark.slow
def test_simplest_walker_first_period_doubling_is_located_to_1e_8(cascade, garcia_gait):
    first = cascade.branches[0]
    assert first.period == 1 and first.end["reason"] == "range_end"
    doublings = [e for e in first.events if e.type == "period_doubling"]
    assert len(doublings) == 1
    pd = doublings[0]
    # Garcia et al. (1998) report the first period doubling near slope 0.0151.
    assert abs(pd.value - 0.0151) < 2e-4
    # A fixed point of G at that slope, with an eigenvalue -1 to 1e-8.
    p = tc.Params(**dict(GARCIA, slope=pd.value))
    q_next, info = tc.poincare_map(jnp.asarray(pd.point.q), p)
    assert int(info.status) == tc.Status.OK
    assert np.max(np.abs(np.asarray(q_next) - pd.point.q)) < 1e-9
    fp = tc.fixed_point(jnp.asarray(pd.point.q), p)
    assert np.min(np.abs(np.asarray(fp.eigenvalues) + 1)) < 1e-8


@pytest.mark.slow
def test_simplest_walker_cascade_is_followed_by_branch_switching(cascade):
    periods = [b.period for b in cascade.branches]
    assert periods[:3] == [1, 2, 4]
    pd1 = next(e for e in cascade.branches[0].events if e.type == "period_doubling").value
    pd2 = next(e for e in cascade.branches[1].events if e.type == "period_doubling").value
    assert pd1 < pd2 < 0.0185
    two = cascade.branches[1]
    # The period-2 branch starts at the first doubling, is stable after it, and is a period-2
    # orbit (not the period-1 one): G(q) != q but G^2(q) = q.
    assert abs(two.points[0].value - pd1) < 1e-4
    mid = two.points[len(two.points) // 2]
    assert mid.stable and pd1 < mid.value < pd2
    p = tc.Params(**dict(GARCIA, slope=mid.value))
    q1, _ = tc.poincare_map(jnp.asarray(mid.q), p)
    q2, _ = tc.poincare_map(q1, p)
    assert np.max(np.abs(np.asarray(q1) - mid.q)) > 1e-3
    assert np.max(np.abs(np.asarray(q2) - mid.q)) < 1e-9


@pytest.mark.slow
def test_continuation_backward_gives_the_same_events(cascade):
    first = cascade.branches[0]
    end = first.points[-1]
    back = continue_branch(tc.Params(**dict(GARCIA, slope=end.value)), "slope", 0.009, q0=end.q, switch=False)
    forward = [(e.type, e.value) for e in first.events]
    backward = [(e.type, e.value) for e in back.branches[0].events][::-1]
    assert [t for t, _ in forward] == [t for t, _ in backward]
    np.testing.assert_allclose([v for _, v in forward], [v for _, v in backward], atol=1e-8)
    assert back.branches[0].end["reason"] == "range_end"


@pytest.fixture(scope="module")
def r0_line():
    p = tc.Params(r0=0.05, **R0_LINE)
    gait = tc.find_gait(p)
    assert gait.status == "ok" and gait.period == 1
    return continue_branch(p, "r0", 0.09, q0=np.asarray(gait.fixed_point), settings=ContinuationSettings(max_period=2))


@pytest.mark.slow
def test_r0_branch_loses_and_regains_stability_by_period_doublings(r0_line):
    first = r0_line.branches[0]
    doublings = [e.value for e in first.events if e.type == "period_doubling"]
    assert len(doublings) == 2
    lo, hi = doublings
    for pt in first.points:
        if pt.value < lo - 1e-4 or pt.value > hi + 1e-4:
            assert pt.stable, pt.value
        elif lo + 1e-4 < pt.value < hi - 1e-4:
            assert not pt.stable, pt.value


@pytest.mark.slow
def test_r0_period_two_branch_equals_the_orbit_a_walk_settles_to(r0_line):
    lo, hi = [e.value for e in r0_line.branches[0].events if e.type == "period_doubling"]
    two = [b for b in r0_line.branches if b.period == 2]
    assert len(two) == 1  # one bubble: switched at one doubling, merging at the other
    assert two[0].end["reason"] == "merge"
    assert {round(two[0].origin, 8), round(two[0].end["value"], 8)} == {round(lo, 8), round(hi, 8)}
    mid = min(two[0].points, key=lambda pt: abs(pt.value - 0.5 * (lo + hi)))
    assert mid.stable
    p = tc.Params(r0=mid.value, **R0_LINE)
    walk = tc.attractor(jnp.asarray(mid.q) + jnp.array([1e-3, 0.0, 0.0]), p)
    assert int(walk.status) == tc.Status.OK and int(walk.period) == 2
    orbit = np.asarray(mid.orbit)
    assert np.min(np.max(np.abs(orbit - np.asarray(walk.q)), axis=1)) < 1e-7


@pytest.mark.slow
def test_cli_continue_prints_one_json_object(capsys, tmp_path):
    plot = tmp_path / "bif.png"
    argv = [
        "continue",
        "--mode",
        "passive",
        "--b",
        "1",
        "--l",
        "1",
        "--g",
        "1",
        "--along",
        "slope",
        "--from",
        "0.014",
        "--to",
        "0.0155",
        "--no-switch",
        "--json",
        "--plot",
        str(plot),
    ]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["parameter"] == "slope" and out["end"]["reason"] == "range_end"
    keys = {"value", "fixed_point", "period", "eigenvalues", "max_abs_eig", "stable", "speed", "mcot"}
    assert keys <= set(out["branch"][0])
    (pd,) = [e for e in out["events"] if e["type"] == "period_doubling"]
    assert {"type", "value", "fixed_point", "eigenvalues", "detail"} <= set(pd)
    assert abs(pd["value"] - 0.0151) < 2e-4
    assert plot.stat().st_size > 10_000


@pytest.mark.parametrize(
    "argv, flag",
    [
        (["continue", "--along", "stiffness", "--from", "1", "--to", "2"], "--along"),
        (["continue", "--along", "r0", "--from", "0.1", "--to", "0.1"], "range"),
        (["continue", "--along", "r0", "--from", "0.1", "--to", "2.0"], "r0"),
        (["continue", "--along", "r0", "--from", "0.1", "--to", "0.12", "--q0", "1,2"], "--q0"),
    ],
)
def test_cli_continue_bad_flags_exit_2_with_one_line(argv, flag, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and flag in err


@pytest.mark.slow
def test_fold_turns_the_branch_back_onto_its_unstable_twin():
    """Along r0 at theta_trig -0.3 the period-1 branch from r0 0.11 folds near r0 0.114 and comes
    back to r0 0.11 on the other side: there the stable gait has an unstable twin. Corrections to
    1e-9: at the default 1e-10, the map's noise floor, the start correction from find_gait's
    point (residual 3.3e-10 by the tracer's program) stalled at 67a6208 and passed before by luck."""
    p = tc.Params(k=100.0, r0=0.11, trig=-0.3)
    gait = tc.find_gait(p)
    assert gait.status == "ok" and gait.period == 1
    settings = ContinuationSettings(tol=1e-9)
    out = continue_branch(p, "r0", 0.16, q0=np.asarray(gait.fixed_point), switch=False, settings=settings)
    branch = out.branches[0]
    (fold,) = [e for e in branch.events if e.type == "fold"]
    assert 0.112 < fold.value < 0.116
    assert np.min(np.abs(fold.point.eigenvalues - 1)) < 1e-6
    assert max(pt.value for pt in branch.points) <= fold.value + 1e-9  # it turns back there
    assert branch.end["reason"] == "range_end" and branch.end["value"] == 0.11
    first, last = branch.points[0], branch.points[-1]
    assert first.stable and not last.stable  # the twin, at the same r0
    assert np.max(np.abs(first.q - last.q)) > 1e-3
    q_next, info = tc.poincare_map(jnp.asarray(last.q), p)
    assert int(info.status) == tc.Status.OK and np.max(np.abs(np.asarray(q_next) - last.q)) < 1e-9


@pytest.mark.slow  # compiles a tracker of its own
def test_track_records_its_sub_steps_and_tracks_the_same(p2, p2_gait):
    from tcaacg_jax.analysis.continuation import track

    target = p2.replace(r0=0.105)
    plain = track(p2_gait.q, p2, target, 1)
    out, log = track(p2_gait.q, p2, target, 1, record=True)
    np.testing.assert_array_equal(np.asarray(out.x), np.asarray(plain.x))
    assert bool(out.converged) and bool(plain.converged)
    made = np.asarray(log.target) > 0
    assert made[0] and np.all(made[: made.sum()])  # the sub-steps fill the first rows
    target_mu, converged = np.asarray(log.target)[made], np.asarray(log.converged)[made]
    assert target_mu[0] == 0.5 and converged[-1] and target_mu[-1] == 1.0  # never one bare jump; it arrived
    assert np.all(np.asarray(log.iterations)[made] <= 5)
