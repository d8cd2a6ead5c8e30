"""Bounding what a long-running process holds: its compiled programs.

Each compiled program of this model maps its machine code in many pieces (XLA:CPU; about 3,000
memory mappings for one Newton solve of the map, measured with ``/proc/self/maps``), and the
programs stay alive in JAX's caches. A process that passes the kernel's ``vm.max_map_count``
(65,530 by default on Linux) aborts with no message: a research script, or a test process,
running many atlases, basins and optimisations compiles dozens of distinct programs. So the
long loops (each atlas chunk) call ``release_if_crowded``, which drops every compiled program
(``jax.clear_caches``) once the process holds a third of that limit; what is needed again is
then reloaded from the persistent compilation cache (``TCAACG_CACHE``) or recompiled. Resident
memory is no such bound: it hardly falls when programs are dropped (the allocator keeps it).
"""

import os
from pathlib import Path

_MAX_MAP_COUNT = Path("/proc/sys/vm/max_map_count")


def memory_mappings() -> int | None:
    """The number of memory mappings of this process (None where /proc is not available)."""
    try:
        with open("/proc/self/maps") as maps:
            return sum(1 for _ in maps)
    except OSError:
        return None


def rss_bytes() -> int | None:
    """This process's resident memory [bytes] (None where /proc is not available)."""
    try:
        with open("/proc/self/statm") as statm:
            return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        return None


def mapping_limit() -> int | None:
    """The kernel's limit on memory mappings per process (None where unknown)."""
    try:
        return int(_MAX_MAP_COUNT.read_text())
    except (OSError, ValueError):
        return None


def release_if_crowded(fraction: float = 1 / 3) -> bool:
    """Drop every compiled program (``jax.clear_caches``) when this process holds more than
    ``fraction`` of ``vm.max_map_count`` memory mappings; returns whether it did. Costs a read of
    ``/proc/self/maps`` (milliseconds)."""
    import jax

    mappings, limit = memory_mappings(), mapping_limit()
    crowded = mappings is not None and limit is not None and mappings > fraction * limit
    if crowded:
        jax.clear_caches()
    return crowded
