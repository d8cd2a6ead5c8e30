"""One core for a benchmark: the process pinned to one CPU and XLA to one thread. Call before
JAX is imported (XLA reads its flags once)."""

import os


def pin_to_one_core(core: int | None = None) -> str:
    """Pin this process to ``core`` (default: the lowest it may use) and XLA to one thread;
    returns a line that says so, for the benchmark's output."""
    core = min(os.sched_getaffinity(0)) if core is None else core
    os.sched_setaffinity(0, {core})
    flags = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + flags).strip()
    return f"one core: process pinned to CPU {core} of {os.cpu_count()}; XLA_FLAGS='{os.environ['XLA_FLAGS']}'"
