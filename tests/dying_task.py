"""A task for worker processes that kills its own process the first time it runs (a marker file
says it already did), as a worker killed mid-chunk; ``tests/test_process_pool.py`` uses it."""

import os
from pathlib import Path


def die_once(marker: str, value):
    if not Path(marker).exists():
        Path(marker).write_text("died")
        os._exit(1)
    return value
