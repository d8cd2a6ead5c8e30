"""Fixed-size blocks over a batch, so that one compiled shape serves every batch size.

A vmapped program compiles once per input shape. Batches are therefore cut into blocks of
exactly ``size`` rows, the last made up with copies of its first row, whose results are dropped.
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
