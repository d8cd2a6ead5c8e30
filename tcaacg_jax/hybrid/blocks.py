"""Fixed-size blocks over a batch, so that one compiled shape serves every batch size.

A vmapped program compiles once per input shape. Batches are therefore cut into blocks of
exactly ``size`` rows, the last made up with copies of its first row, whose results are dropped.
Within a block, ``lane_pool`` runs one state machine per row a few lanes at a time, refilling a
lane as soon as its row has finished.
"""

import numpy as np


def padded(rows: np.ndarray, size: int) -> np.ndarray:
    """The indices ``rows`` made up to a multiple of ``size`` with copies of the first."""
    return np.concatenate([rows, np.repeat(rows[:1], -len(rows) % size)])


def blocks(index, size: int):
    """Yield ``(rows, padded_rows)`` over consecutive blocks of the indices ``index``: ``rows`` the
    (at most ``size``) indices of a block, ``padded_rows`` the same made up to exactly ``size``."""
    index = np.asarray(index)
    for start in range(0, len(index), size):
        rows = index[start : start + size]
        yield rows, padded(rows, size)


def lane_pool(start, tick, finished, result, inputs, n, lanes: int):
    """Run one state machine per row of ``inputs`` (a pytree whose leaves share a leading axis of
    N rows), ``lanes`` rows at a time, and return each row's ``result``; rows from ``n`` on (``n``
    may be traced) are not run, and their results are zero.

    A vmapped ``while_loop`` runs until its slowest member has finished, every lane with it. Here
    each iteration ``tick``s every lane once, and a lane whose machine has ``finished`` writes its
    result and takes the next row of the queue at once, so no row waits for another. The machine:
    ``start(row) -> state``, ``tick(state, row) -> state``, ``finished(state) -> bool`` and
    ``result(state) -> pytree``, each for one row (they are vmapped here). Jit-able; N and
    ``lanes`` static."""
    import jax
    import jax.numpy as jnp

    size = jax.tree_util.tree_leaves(inputs)[0].shape[0]
    lanes = min(lanes, size)

    def take(items):  # the lanes' rows; an index past the queue reads its last row (never used)
        return jax.tree_util.tree_map(lambda a: a[jnp.minimum(items, size - 1)], inputs)

    def select(mask, new, old):  # per lane
        return jax.tree_util.tree_map(
            lambda a, b: jnp.where(mask.reshape(mask.shape + (1,) * (a.ndim - 1)), a, b), new, old
        )

    def body(c):
        s, items, queued, out = c
        s = jax.vmap(tick)(s, take(items))
        done = jax.vmap(finished)(s) & (items < n)
        out = jax.tree_util.tree_map(
            lambda o, r: o.at[jnp.where(done, items, size)].set(r, mode="drop"), out, jax.vmap(result)(s)
        )
        items = jnp.where(done, queued + jnp.cumsum(done) - 1, items)
        return select(done, jax.vmap(start)(take(items)), s), items, queued + jnp.sum(done), out

    items = jnp.arange(lanes)
    s = jax.vmap(start)(take(items))
    out = jax.tree_util.tree_map(lambda a: jnp.zeros((size,) + a.shape[1:], a.dtype), jax.vmap(result)(s))
    _, _, _, out = jax.lax.while_loop(lambda c: jnp.any(c[1] < n), body, (s, items, jnp.asarray(lanes), out))
    return out


def while_pool(start, going, step, result, inputs, n, lanes: int):
    """``jax.lax.while_loop(going, step, start(row))`` per row of ``inputs``, ``lanes`` rows at a
    time (``lane_pool``), returning each row's ``result``: ``start(row) -> c``, ``going(c, row) ->
    bool``, ``step(c, row) -> c``, ``result(c) -> pytree``, each for one row. A lane keeps its ``c``
    once it stops going (so the other lanes' ticks leave it as it was) until it is refilled."""
    import jax
    import jax.numpy as jnp

    def first(row):
        c = start(row)
        return c, going(c, row)

    def tick(state, row):
        c, on = state
        c = jax.tree_util.tree_map(lambda a, b: jnp.where(on, a, b), step(c, row), c)
        return c, going(c, row)

    return lane_pool(first, tick, lambda state: ~state[1], lambda state: result(state[0]), inputs, n, lanes)
