"""``find_gait``'s coarse search (``analysis/gait.py``): where the walk from the default start
does not settle onto a gait, the search over the grid of coarse starts finds it, either by a
coarse walk that settles (p2) or, where no coarse walk settles, by Newton from the coarse
starts (r0 = 0.13, trig = -0.19). The gait it returns is checked by the Poincare map itself
(G(q) = q), against the fixed point known from elsewhere (README; continuation in r0), and by a
walk from a perturbed start that comes back to it.

Slow (the searches; the unpowered walkers are answered at once): the 150-step walk, the vmapped walks of the 343 coarse starts and Newton compile for
about 1.5 min on 2 cores, the batched Newton of the last stage for another 40 s."""

import jax.numpy as jnp
import numpy as np
import pytest

import tcaacg_jax as tc
from tcaacg_jax.analysis.search import default_start

N_STEPS = 150  # find_gait's default walk


def assert_fixed_point_of_the_map(q, params):
    q_next, info = tc.poincare_map(jnp.asarray(q), params)
    assert int(info.status) == tc.Status.OK
    assert np.max(np.abs(np.asarray(q_next) - q)) <= 1e-9


def walk_from_default_start_misses(params, q_star):
    """The walk ``find_gait`` tries first: it fails, or ends away from the gait."""
    qs, infos = tc.simulate(jnp.asarray(default_start(params)), params, N_STEPS)
    failed = int(infos.status[-1]) != tc.Status.OK
    return failed or np.max(np.abs(np.asarray(qs[-1]) - q_star)) > 1e-3, failed


def assert_returns_after_a_nudge(q, params, nudge):
    qs, infos = tc.simulate(jnp.asarray(q + nudge), params, N_STEPS)
    assert int(infos.status[-1]) == tc.Status.OK
    assert np.max(np.abs(np.asarray(qs[-1]) - q)) <= 1e-7


@pytest.mark.slow
def test_coarse_walks_find_p2_where_the_walk_from_the_default_start_fails(p2):
    p2_q = np.array([1.30770182, 0.55011335, 0.75107535])  # README: `tcaacg basins` at p2
    misses, failed = walk_from_default_start_misses(p2, p2_q)
    assert misses and failed  # the default start falls out of p2's small basin
    gait = tc.find_gait(p2)
    assert gait.status == "ok" and gait.period == 1
    assert gait.search.startswith("settled from") and gait.search.endswith("of 343 coarse starts")
    q = np.array(gait.fixed_point)
    assert_fixed_point_of_the_map(q, p2)
    np.testing.assert_allclose(q, p2_q, rtol=0, atol=1e-8)
    assert_returns_after_a_nudge(q, p2, np.array([1e-3, 0.0, 1e-2]))


@pytest.mark.slow
def test_newton_from_the_coarse_starts_finds_a_gait_no_walk_settles_to():
    p = tc.Params(k=100.0, r0=0.13, trig=-0.19)
    # Its fixed point by continuation in r0 from p2's branch at trig -0.19 (gait_metrics, 0.0025 steps).
    q_star = np.array([1.3760975462, 0.5823372575, 0.7384066112])
    misses, _ = walk_from_default_start_misses(p, q_star)
    assert misses
    gait = tc.find_gait(p)
    assert gait.status == "ok" and gait.period == 1 and gait.search == "Newton from coarse starts"
    q = np.array(gait.fixed_point)
    assert_fixed_point_of_the_map(q, p)
    np.testing.assert_allclose(q, q_star, rtol=0, atol=1e-8)
    assert_returns_after_a_nudge(q, p, np.array([1e-4, 0.0, 1e-3]))


@pytest.mark.parametrize(
    "params",
    [
        tc.Params(k=100.0, r0=0.0, trig=-0.3),
        tc.Params(mode="impulsive", energy=0.0),
        tc.Params(mode="passive", b=1.0, slope=0.0),
        tc.Params(mode="passive", b=1.0, slope=-0.01),
    ],
    ids=["spring r0 0", "impulsive E 0", "passive level", "passive uphill"],
)
def test_a_walker_nothing_powers_has_no_gait(params):
    # Heel strike loses energy at every step of nonzero length and nothing puts it back, so
    # there is no gait; the search (at r0 = 0 it converged towards standing still: 0.75 mm steps,
    # |lambda| 0.999997) is not run.
    gait = tc.find_gait(params)
    assert gait.status == "no_gait" and gait.search.startswith("nothing powers the walker")
