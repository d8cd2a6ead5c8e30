"""The JAX map agrees with an independent plain scipy implementation of docs/model.md
(``reference_scipy.py``: solve_ivp, DOP853, directional terminal events, rtol 1e-12) on
random (state, parameter) points: walking ones (next state to 1e-8) and ones that fail in
every way (same status code)."""

from collections import Counter

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import params_dict
from reference_scipy import reference_step

import tcaacg_jax as tc

POOL = 1000  # shared with test_vmap's batch shape: one compile


def spring_pool(seed=0):
    """Random walkers and liftoff states around where gaits live, most of which fail."""
    rng = np.random.default_rng(seed)
    n = POOL
    p = tc.Params(
        k=rng.uniform(50, 400, n),
        r0=rng.uniform(0.0, 0.16, n),
        trig=rng.uniform(-0.6, 0.3, n),
        slope=rng.choice([0.0, 0.02], n),
        b=rng.uniform(0.3, 1.0, n),
    )
    lo = np.arccos(1.0 / (1.0 + np.asarray(p.r0)))
    q = np.stack([rng.uniform(0.0, 3.0, n), lo + rng.uniform(0.0, 0.5, n), rng.uniform(-4, 4, n)], axis=1)
    return q, p


def rigid_pool(mode, seed=1):
    rng = np.random.default_rng(seed)
    n = 200
    p = tc.Params(mode=mode, energy=rng.uniform(0, 1.0, n), slope=rng.uniform(0, 0.05, n), b=rng.uniform(0.3, 1.0, n))
    q = np.stack([rng.uniform(0.0, 3.0, n), rng.uniform(0.0, 0.5, n), rng.uniform(-4, 4, n)], axis=1)
    return q, p


def pick(statuses, per_status):
    chosen = []
    for code in np.unique(statuses):
        chosen.extend(np.nonzero(statuses == code)[0][:per_status].tolist())
    return chosen


def creeping_start():
    """theta_s' just enough to pass the apex: the walker creeps over it and never strikes."""
    p = tc.Params(k=100.0, r0=0.05, trig=-0.6)
    theta_s = -0.3
    rate = np.sqrt(2 * 9.81 * (1 - np.cos(theta_s))) + 1e-9
    return np.array([rate, np.arccos(np.cos(theta_s) / 1.05), 0.0]), p


@pytest.fixture(scope="module")
def pools():
    """The three random pools with their batched maps: ``[(q, params, q_next, info)]``."""
    out = []
    for q, p in (spring_pool(), rigid_pool("impulsive"), rigid_pool("passive")):
        q_next, info = tc.map_batch(jnp.asarray(q), p)
        out.append((q, p, np.asarray(q_next), info))
    return out


@pytest.fixture(scope="module")
def cases(pools):
    out = []
    for (q, p, _, info), per_status in zip(pools, (4, 3, 3)):
        out += [(q[i], p[i]) for i in pick(np.asarray(info.status), per_status)]
    out.append(creeping_start())
    return out


@pytest.mark.slow
def test_reference_agrees_on_every_random_point_but_a_few_at_the_tolerance(pools):
    """Every member of the pools (1,000 spring walkers, 200 impulsive, 200 passive), batched as
    sweeps run them, against the scipy model: the status code, and where both walk the next
    state (1e-8), step time and pushoff class. Measured at the default tolerances (rtol 1e-11):
    1,396 of the 1,400 agree. The 4 others are tolerance effects: two guard excursions shorter
    than one solver step that the package misses (at rtol 1e-13 it agrees), one member at a
    near-degenerate boundary whose batched and single maps differ in the last bits, and one
    next state 1.7e-8 off. Allowed: 0.5 % (7), none of them more than 1e-7 off in the state."""
    seen, disagree = Counter(), []
    for q, p, q_next, info in pools:
        status = np.asarray(info.status)
        for i in range(len(q)):
            ref = reference_step(q[i], params_dict(p[i]))
            name = tc.status_name(int(status[i]))
            seen[(p.mode, name)] += 1
            if name != ref["status"]:
                disagree.append((p.mode, i, name, ref["status"]))
            elif name == "ok":
                error = np.max(np.abs(q_next[i] - ref["q_next"]))
                assert error < 1e-7, (p.mode, i, error)
                if error > 1e-8 or abs(float(info.step_time[i]) - ref["step_time"]) > 1e-8:
                    disagree.append((p.mode, i, "q_next", error))
                assert tc.PUSHOFF_CLASS_NAMES[int(info.pushoff_class[i])] == ref["pushoff_class"]
    assert sum(seen.values()) == POOL + 400 and seen[("spring", "ok")] >= 50, seen
    assert len(disagree) <= 7, disagree
