"""The impulsive pushoff at each timing (docs/model.md, "Impulsive pushoff timing"): Kuo's (2002)
closed forms for the simplest walker's collision, the energy balance of every timing at a gait,
``post`` as ``flight``, ``pre`` as before, the fronts' ordering, and the parameter's checks."""

import jax.numpy as jnp
import numpy as np
import pytest

import tcaacg_jax as tc
from tcaacg_jax.analysis.gait import fixed_point
from tcaacg_jax.model.geometry import hip_velocity, u, u_perp
from tcaacg_jax.model.liftoff import stance_start
from tcaacg_jax.model.params import PUSHOFF_TIMINGS

M_B = 1.0
# Period-1 gaits at E = 0.605 J (level ground, defaults otherwise): starts inside their basins.
STARTS = {
    "pre": [1.88, 0.529, 0.923],
    "post_pinned": [1.494, 0.4137, 1.011],
    "simultaneous": [1.701, 0.4748, 0.990],
}


def _impulsive(timing, energy=0.605):
    return tc.Params(mode="impulsive", energy=energy, pushoff_timing=timing)


def _strike(alpha, v, swing_rate=0.3):
    """A rigid-leg strike state: trailing leg at alpha, front leg at -alpha, hip speed v across
    the trailing leg."""
    return jnp.array([alpha, v / 1.0, 0.0, 0.0, -alpha, swing_rate])


def _speed_after(hit):
    return float(jnp.linalg.norm(1.0 * hit.z[1] * u_perp(hit.z[0])))


# Kuo 2002, the simplest walker's collision at speed v and half inter-leg angle alpha: the
# pushoff energy that keeps the speed (docs/model.md, "Kuo's ratio").
CLOSED_FORM = {
    "pre": lambda v, a: 0.5 * M_B * v**2 * np.tan(a) ** 2,
    "post_pinned": lambda v, a: 0.5 * M_B * v**2 * np.sin(2 * a) ** 2,
    "simultaneous": lambda v, a: M_B * v**2 * np.sin(a) ** 2,
}


@pytest.mark.parametrize("timing", sorted(CLOSED_FORM))
@pytest.mark.parametrize("alpha", [0.01, 0.1, 0.2, 0.35])
def test_kuo_closed_form_energy_keeps_the_speed_through_the_collision(timing, alpha):
    v = 1.3
    energy = CLOSED_FORM[timing](v, alpha)
    y = _strike(alpha, v)
    hit = tc.heel_strike(y, _impulsive(timing, energy), jnp.asarray(False))
    assert not bool(hit.stall) and not bool(hit.flight)
    assert _speed_after(hit) == pytest.approx(v, rel=1e-12)
    # The same impulse in every timing, P = m_b v tan(alpha); only its work differs.
    assert float(hit.push) == pytest.approx(M_B * v * np.tan(alpha), rel=1e-12)
    if timing == "simultaneous":
        assert float(hit.front) == pytest.approx(M_B * v * np.tan(alpha), rel=1e-11)  # Q = P > 0: a push
    # 1 % more energy: faster (the closed form is the steady energy, not a bound).
    more = tc.heel_strike(y, _impulsive(timing, 1.01 * energy), jnp.asarray(False))
    assert _speed_after(more) > v * (1 + 1e-8)


def test_kuo_ratios_tend_to_four_and_two_for_small_steps():
    for alpha in (0.01, 0.1, 0.2, 0.35):
        pre, post, sim = (CLOSED_FORM[t](1.0, alpha) for t in ("pre", "post_pinned", "simultaneous"))
        assert post / pre == pytest.approx(4 * np.cos(alpha) ** 4, rel=1e-12)
        assert sim / pre == pytest.approx(2 * np.cos(alpha) ** 2, rel=1e-12)
    assert CLOSED_FORM["post_pinned"](1.0, 0.01) / CLOSED_FORM["pre"](1.0, 0.01) == pytest.approx(4, rel=5e-4)
    assert CLOSED_FORM["simultaneous"](1.0, 0.01) / CLOSED_FORM["pre"](1.0, 0.01) == pytest.approx(2, rel=2e-4)


@pytest.mark.parametrize("timing", PUSHOFF_TIMINGS)
def test_every_collision_balances_energy_in_against_the_impact_loss(timing):
    """1/2 m_b (|v+|^2 - |v-|^2) = E - impact loss, and the hip leaves across the front leg, for
    random strike states (rigid legs, 2 alpha in 0.2-1.4 rad, random swing rates) and energies."""
    rng = np.random.default_rng(7)
    for _ in range(12):
        two_alpha = rng.uniform(0.2, 1.4)
        theta_s = rng.uniform(0.05, two_alpha - 0.05)
        y = jnp.array([theta_s, rng.uniform(0.3, 2.5), 0.0, 0.0, theta_s - two_alpha, rng.uniform(-1, 1)])
        energy = rng.uniform(0.0, 1.5)
        p = _impulsive(timing, energy)
        hit = tc.heel_strike(y, p, jnp.asarray(False))
        v_minus = hip_velocity(y, 1.0)
        v_plus = hit.z[1] * u_perp(hit.z[0])
        change = 0.5 * M_B * float(v_plus @ v_plus - v_minus @ v_minus)
        assert change == pytest.approx(energy - float(hit.loss), abs=1e-12)
        assert float(hit.loss) >= 0 or bool(hit.flight)  # a pulling front leg would do positive work
        # The pushoff's work is E: P u_s . (v_start + v_end)/2, v_start/end of the pushoff's instant.
        assert float(hit.push) >= 0
        assert bool(hit.flight) == (timing in ("post", "simultaneous") and float(hit.front) < 0)


def test_post_pushoff_needs_a_pulling_front_leg():
    """For legs less than 90 deg apart, a push after the collision has a component along the front
    leg, away from its toe, that only a pull (Q = -P cos 2 alpha < 0) cancels: ``post`` is
    ``flight`` at every E > 0 and the passive walker at E = 0; ``post_pinned`` allows the pull."""
    y = _strike(0.3, 1.2)
    for energy in (1e-6, 0.1, 1.0):
        post = tc.heel_strike(y, _impulsive("post", energy), jnp.asarray(False))
        pinned = tc.heel_strike(y, _impulsive("post_pinned", energy), jnp.asarray(False))
        assert bool(post.flight) and not bool(pinned.flight)
        assert float(post.front) == pytest.approx(-float(post.push) * np.cos(0.6), rel=1e-12) and float(post.front) < 0
        np.testing.assert_array_equal(post.z, pinned.z)  # the same map; only the contact rule differs
    assert not bool(tc.heel_strike(y, _impulsive("post", 0.0), jnp.asarray(False)).flight)
    _, info = tc.poincare_map(jnp.asarray(STARTS["pre"]), _impulsive("post"))
    assert int(info.status) == tc.Status.FLIGHT


def test_pre_is_the_default_and_unchanged():
    """The default timing is ``pre``, and the map gives what it gave before timings existed (the
    numbers below from commit 970c526: one step from a start near the E = 0.605 J gait). Equal
    bit for bit until the model's sines and cosines became polynomials (``model/sincos.py``), which
    round differently in the last place: now to the solver's accuracy."""
    assert tc.Params(mode="impulsive").pushoff_timing == "pre"
    q_next, info = tc.poincare_map(jnp.asarray(STARTS["pre"]), _impulsive("pre"))
    np.testing.assert_allclose(q_next, [1.8813681820514871, 0.5284482592461455, 0.9248374440647894], rtol=1e-10)
    assert float(info.impact_loss) == pytest.approx(0.5996966043236374, rel=1e-10)
    assert float(info.speed) == pytest.approx(1.1699519956019016, rel=1e-10)
    assert float(info.mcot) == pytest.approx(0.06115877832625759, rel=1e-10)
    # And the collision of pre is the impulse along the trailing leg, then the inelastic strike.
    y = _strike(0.3, 1.2)
    p = _impulsive("pre", 0.4)
    v = hip_velocity(y, p.l)
    v = v + (-(v @ u(y[0])) + jnp.sqrt((v @ u(y[0])) ** 2 + 2 * 0.4 / M_B)) * u(y[0])
    v = v - (v @ u(y[4])) * u(y[4])
    hit = tc.heel_strike(y, p, jnp.asarray(False))
    assert float(hit.z[1]) == float(v @ u_perp(y[4]) / 1.0)


ENERGIES = (0.605, 0.3, 0.45, 0.8, 1.0)  # 0.605 first: the others start from its gait
# Newton's tolerance for these gaits. At fixed_point's default (1e-9) it stops at residuals up to
# 3e-10, and at a gait the impact loss differs from E by ~4x the residual (the hip energy of G(q)
# against q's): up to 9e-10, against the 1e-9 checked. The map's own floor is ~1e-11-1e-10.
GAIT_TOL = 3e-11


@pytest.fixture(scope="module")
def gaits():
    """The period-1 gait of each walking timing at E = 0.605 J, and at the other ENERGIES continued from it."""
    out = {}
    for timing, start in STARTS.items():
        out[timing] = {}
        for energy in ENERGIES:
            q = jnp.asarray(start) if energy == 0.605 else out[timing][0.605].q
            fp = fixed_point(q, _impulsive(timing, energy), tol=GAIT_TOL)  # one compile per timing
            # Newton stops at the floor where 3e-11 is out of reach (simultaneous at E = 0.3).
            assert float(fp.residual) < 1e-9 and float(fp.max_abs_eig) < 1, (timing, energy)
            out[timing][energy] = fp
    return out


@pytest.mark.slow
@pytest.mark.parametrize("timing", sorted(STARTS))
def test_energy_balance_at_a_gait_and_over_a_step(timing, gaits):
    """At the gait the impact loss is E (level ground: what goes in comes out) and the mCoT is
    E / (m_b g d); from a start off the gait the hip's energy changes by E - impact loss (single
    support conserves it)."""
    p = _impulsive(timing)
    fp = gaits[timing][0.605]
    _, info = tc.poincare_map(fp.q, p)
    assert int(info.status) == tc.Status.OK
    assert abs(float(info.impact_loss) - 0.605) / 0.605 <= 1e-9
    assert float(info.energy_in) == 0.605
    assert float(info.mcot) == pytest.approx(0.605 / (9.81 * float(info.step_length)), rel=1e-14)
    q = fp.q + jnp.array([0.01, 0.0, 0.05])
    q_next, info = tc.poincare_map(q, p)
    assert int(info.status) == tc.Status.OK

    def hip(q):
        y0, _ = stance_start(q, p)
        return float(tc.hip_energy(y0[0], y0[1], p.l, p))

    assert abs(hip(q_next) - hip(q) - float(info.energy_in - info.impact_loss)) <= 1e-9 * hip(q)


@pytest.mark.slow
def test_fronts_order_pre_then_simultaneous_then_post_pinned(gaits):
    """The same energy buys the most speed before the collision, less with it and least after it
    (Kuo's 1 : 2 : 4): at each E the gaits' speeds are in that order, and on the fronts of these
    gaits ``pre`` is cheaper than ``simultaneous`` at every speed both reach, which is cheaper than
    ``post_pinned``."""
    from tcaacg_jax.analysis.pareto import compare_fronts

    fronts = {}
    for timing, by_energy in gaits.items():
        speed, mcot = [], []
        for energy, fp in sorted(by_energy.items()):
            _, info = tc.poincare_map(fp.q, _impulsive(timing, energy))
            speed.append(float(info.speed))
            mcot.append(float(info.mcot))
        fronts[timing] = {"speed": np.array(speed), "mcot": np.array(mcot)}
    assert np.all(fronts["pre"]["speed"] > fronts["simultaneous"]["speed"])
    assert np.all(fronts["simultaneous"]["speed"] > fronts["post_pinned"]["speed"])
    for cheap, costly in (("pre", "simultaneous"), ("simultaneous", "post_pinned")):
        versus = compare_fronts(fronts[cheap], fronts[costly])
        assert versus["speeds"].size and versus["cheaper_fraction"] == 1.0, (cheap, costly)


def test_timing_is_checked_and_static():
    with pytest.raises(ValueError, match=r"pushoff_timing must be one of .*'pre'.*'simultaneous'"):
        tc.Params(mode="impulsive", pushoff_timing="late")
    with pytest.raises(ValueError, match="pushoff_timing 'post' needs mode='impulsive'"):
        tc.Params(mode="spring", pushoff_timing="post")
    p = tc.Params(mode="impulsive", energy=np.array([0.3, 0.4]), pushoff_timing="simultaneous")
    assert p.replace(energy=0.3).pushoff_timing == "simultaneous" and p[1].pushoff_timing == "simultaneous"


@pytest.mark.parametrize(
    "command",
    [["walk"], ["atlas", "--energy", "0.5:0.6:2"], ["continue", "--along", "energy", "--from", "0.5", "--to", "0.6"]],
)
def test_cli_pushoff_timing(command, capsys):
    from tcaacg_jax import cli

    assert cli.main([*command, "--pushoff-timing", "later"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tcaacg: error: --pushoff-timing: invalid choice: 'later'") and "\n" not in err
    assert cli.main([*command, "--mode", "spring", "--pushoff-timing", "post"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "tcaacg: error: --pushoff-timing: applies to --mode impulsive only, got --mode spring"


def test_every_command_with_a_mode_takes_a_timing():
    import argparse

    from tcaacg_jax import cli

    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name, parser in sub.choices.items():
        actions = {o: a for a in parser._actions for o in a.option_strings}
        if "--mode" in actions:
            assert tuple(actions["--pushoff-timing"].choices) == PUSHOFF_TIMINGS, name
