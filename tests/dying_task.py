"""Tasks for worker processes that kill their own process the first time they run (a marker
file says it already did), as a worker killed mid-chunk; ``tests/test_process_pool.py`` uses them."""

import os
from concurrent.futures import Executor
from pathlib import Path


def die_once(marker: str, value):
    if not Path(marker).exists():
        Path(marker).write_text("died")
        os._exit(1)
    return value


def die_once_after(marker: str, fn, *args):
    """``fn(*args)``, but the first time its worker process dies once the work is done, before
    the result is sent back: the chunk is lost with the process."""
    out = fn(*args)
    return die_once(marker, out)


class DyingOnce(Executor):
    """Submits every task to ``pool`` through ``die_once_after``: the first task to finish kills its worker."""

    def __init__(self, pool, marker: str):
        self.pool, self.marker = pool, marker

    def submit(self, fn, /, *args, **kwargs):
        assert not kwargs
        return self.pool.submit(die_once_after, self.marker, fn, *args)
