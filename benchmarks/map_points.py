"""The walkers of the map benchmarks (``bench_map.py``, ``profile_map.py``): around the paper's p2
(k 100 +- 10, r0 0.11 +- 0.02, trig -0.25 +- 0.15), started near its gait, so that a batch mixes
walking and failing steps as sweeps do."""

import numpy as np

Q_GAIT = np.array([1.30770182, 0.55011335, 0.75107535])  # p2's fixed point


def points(n: int, seed: int = 0):
    """``n`` states (n, 3) and their walkers (``Params`` of shape (n,)), the same for a seed."""
    import jax.numpy as jnp

    import tcaacg_jax as tc

    rng = np.random.default_rng(seed)
    p = tc.Params(
        k=100 + rng.uniform(-10, 10, n), r0=0.11 + rng.uniform(-0.02, 0.02, n), trig=-0.25 + rng.uniform(-0.15, 0.15, n)
    )
    q = Q_GAIT + rng.normal(0, [0.03, 0.005, 0.1], (n, 3))
    return jnp.asarray(q), p
