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
def cases():
    out = []
    q, p = spring_pool()
    _, info = tc.map_batch(jnp.asarray(q), p)
    out += [(q[i], p[i]) for i in pick(np.asarray(info.status), 4)]
    for mode in ("impulsive", "passive"):
        q, p = rigid_pool(mode)
        _, info = tc.map_batch(jnp.asarray(q), p)
        out += [(q[i], p[i]) for i in pick(np.asarray(info.status), 3)]
    out.append(creeping_start())
    return out


def test_reference_agrees_on_status_and_next_state(cases, p2, p2_gait):
    # plus states near the p2 gait, where the next state is compared
    rng = np.random.default_rng(3)
    near = [(np.asarray(p2_gait.q) + rng.normal(0, [0.01, 0.003, 0.05]), p2) for _ in range(6)]
    seen, compared = Counter(), 0
    for q, p in cases + near:
        q_next, info = tc.poincare_map(jnp.asarray(q), p)
        ref = reference_step(q, params_dict(p))
        name = tc.status_name(int(info.status))
        assert name == ref["status"], (q, params_dict(p), name, ref["status"])
        seen[(p.mode, name)] += 1
        if name == "ok":
            np.testing.assert_allclose(np.asarray(q_next), ref["q_next"], rtol=0, atol=1e-8)
            assert float(info.step_time) == pytest.approx(ref["step_time"], abs=1e-8)
            assert float(info.step_length) == pytest.approx(ref["step_length"], abs=1e-8)
            assert float(info.impact_loss) == pytest.approx(ref["impact_loss"], abs=1e-8)
            assert tc.PUSHOFF_CLASS_NAMES[int(info.pushoff_class)] == ref["pushoff_class"]
            compared += 1
    assert len(cases) + len(near) >= 20 and compared >= 10
    spring_codes = {name for mode, name in seen if mode == "spring"}
    assert {"ok", "fall_back", "flight", "stall", "late_liftoff", "no_strike"} <= spring_codes, seen
