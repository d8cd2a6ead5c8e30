"""Where a chunk of the batched map spends its time: what limits ``bench_map.py``'s figure.

    python benchmarks/profile_map.py [--chunk 128] [--core 0]

One chunk of ``--chunk`` walkers from ``map_points.py`` (``bench_map.py``'s, around p2, mixing
walking and failing steps), one core, XLA on one thread, no persistent compilation cache. Measured:

- the chunk's step (``poincare.map_step`` vmapped over it, as ``map_batch`` runs each chunk);
- the lockstep: a vmapped solve runs until its slowest member is done, so the chunk runs, per
  single-support segment, the most solver steps any member takes in it, and again in double
  support. Their sum is the solver iterations the chunk pays for, against the steps per member;
- the cost of one solver iteration of the chunk and the fixed cost of a solve, from
  single-support solves over two spans with the stance guards as their event, shifted so that it
  never fires (each step evaluates it, as in a real segment), and the mode an input (as in a
  real segment): (t2 - t1) / (steps2 - steps1) and what is left of the shorter one;
- the iterations of the events' root finds (``rootfind.Illinois``), counted in one more run with
  a host callback: each root find of a vmapped solve also runs until its slowest member is done.

Then the chunk's time is split into its solver iterations (iterations x cost), its solves' fixed
costs (solves run x fixed cost) and the rest: the root finds, the guards at each segment's ends,
heel strike, double-support set-up and liftoff, and the loop's bookkeeping. Times are the best
of 7 runs.
"""

import argparse
import sys
import time
from pathlib import Path

_parser = argparse.ArgumentParser()
_parser.add_argument("--chunk", type=int, default=128, help="walkers in the chunk (map_batch's default)")
_parser.add_argument("--core", type=int, default=0, help="the CPU core to pin the process to")
ARGS = _parser.parse_args()
sys.path.insert(0, str(Path(__file__).resolve().parent))
from pinning import pin_to_one_core  # noqa: E402

PINNED = pin_to_one_core(ARGS.core)

import jax  # noqa: E402
import numpy as np  # noqa: E402
from map_points import points  # noqa: E402

from tcaacg_jax.hybrid.poincare import DEFAULT_CONFIG, map_step  # noqa: E402
from tcaacg_jax.hybrid.rootfind import Illinois  # noqa: E402
from tcaacg_jax.hybrid.stance import _first_event, _segment, stance_start_state  # noqa: E402
from tcaacg_jax.model import guards  # noqa: E402
from tcaacg_jax.model.liftoff import stance_start  # noqa: E402
from tcaacg_jax.model.single_support import single_support_field  # noqa: E402
from tcaacg_jax.model.status import Status  # noqa: E402

CONFIG = DEFAULT_CONFIG


def best(program, *args, repeats=7):
    """Seconds of the best of ``repeats`` runs of the compiled ``program``."""
    jax.block_until_ready(program(*args))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(program(*args))
        times.append(time.perf_counter() - start)
    return min(times)


def segment_steps(q, p):
    """Solver steps of each member in each single-support segment, (chunk, max_segments), with
    ``stance.single_support``'s own segment (one program per segment, so each is read)."""

    def start(q, p):
        y0, valid = stance_start(q, p)
        return stance_start_state(y0, ~valid)

    def one(s, p):
        t_max = CONFIG.max_step_time * guards.time_scale(p)
        return _segment(p, CONFIG, t_max)(s, None)[0]

    s = jax.jit(jax.vmap(start))(q, p)
    advance = jax.jit(jax.vmap(one))
    counts = []
    for _ in range(CONFIG.max_segments):
        before = np.asarray(s.n_steps)
        s = advance(s, p)
        counts.append(np.asarray(s.n_steps) - before)
    return np.stack(counts, axis=1)


def unfired_solve(span):
    """Single support from each start over ``span`` [s], its event the stance guards plus 10.
    The mode (``extending``, ``swing``) is an input, as in a real segment, where it differs
    between members: as a constant, XLA would drop the field's and guards' other branches."""

    def one(q, p, extending, swing):
        y0, _ = stance_start(q, p)
        args = (p, extending, swing)
        never = lambda t, y, args: _first_event(t, y, args) + 10.0  # noqa: E731
        return CONFIG.solve(single_support_field, 0.0, span, y0, args, never).stats["num_steps"]

    return jax.jit(jax.vmap(one))


def root_find_iterations(q, p) -> tuple[int, int]:
    """(root finds, their iterations) in one run of the chunk's step, counted on the host."""
    counts = {"init": 0, "step": 0}
    originals = {name: getattr(Illinois, name) for name in counts}

    def counted(name):
        def method(self, *args, **kwargs):
            jax.debug.callback(lambda: counts.__setitem__(name, counts[name] + 1))
            return originals[name](self, *args, **kwargs)

        return method

    try:
        for name in counts:
            setattr(Illinois, name, counted(name))
        jax.clear_caches()  # the step is traced again, with the counting methods
        jax.block_until_ready(jax.jit(jax.vmap(lambda q, p: map_step(q, p, CONFIG)[1]))(q, p))
    finally:
        for name, method in originals.items():
            setattr(Illinois, name, method)
    return counts["init"], counts["step"]


def main():
    n = ARGS.chunk
    q, p = points(n)
    print(PINNED)
    print(f"JAX {jax.__version__}; one chunk of {n} walkers around p2 (bench_map.py's points), default solver settings")

    step = jax.jit(jax.vmap(lambda q, p: map_step(q, p, CONFIG)[1]))
    chunk_s = best(step, q, p)
    info = step(q, p)
    total = np.asarray(info.solver_steps)
    per_segment = segment_steps(q, p)
    ds = total - per_segment.sum(axis=1)
    ss_solves = int(np.sum(per_segment.max(axis=0) > 0))
    iterations = int(per_segment.max(axis=0).sum() + ds.max())
    walked = float(np.mean(np.asarray(info.status) == Status.OK))

    spans, costs = (0.1, 0.4), []
    for span in spans:
        program = unfired_solve(span)
        modes = (np.zeros(n, bool), np.full(n, guards.UNARMED, np.int32))
        costs.append((best(program, q, p, *modes), float(np.max(program(q, p, *modes)))))
    (t1, k1), (t2, k2) = costs
    per_iteration = (t2 - t1) / (k2 - k1)
    fixed = t1 - k1 * per_iteration
    solves = ss_solves + 1
    root_finds, root_iterations = root_find_iterations(q, p)
    in_iterations, in_fixed = iterations * per_iteration, solves * fixed

    print(f"\nthe chunk's step: {1e3 * chunk_s:.2f} ms ({n / chunk_s:,.0f} maps/s), {walked:.0%} walk")
    print(
        f"solver steps per member: {total.mean():.1f} mean, {total.max()} max; "
        f"per segment (most in the chunk): {' + '.join(str(m) for m in per_segment.max(axis=0) if m)} "
        f"in single support + {ds.max()} in double support = {iterations} iterations "
        f"({iterations / total.mean():.2f}x the mean member's steps)"
    )
    print(
        f"one solver iteration of the chunk: {1e6 * per_iteration:.1f} us ({1e9 * per_iteration / n:.0f} ns a member); "
        f"fixed cost of a solve: {1e6 * fixed:.0f} us (solves of {k1:.0f} and {k2:.0f} steps: "
        f"{1e3 * t1:.2f} and {1e3 * t2:.2f} ms)"
    )
    print(f"root finds: {root_finds}, {root_iterations} Illinois iterations in all (each the slowest member's)")
    print("\n| part of the chunk's step | ms | share |\n|---|---|---|")
    lockstep = (iterations - total.mean()) * per_iteration
    rows = {
        f"solver iterations ({iterations} x {1e6 * per_iteration:.1f} us)": in_iterations,
        f"of them, lockstep's extra ({iterations - total.mean():.1f} iterations over the mean member's)": lockstep,
        f"fixed costs of the {solves} solves run": in_fixed,
        f"the rest: {root_finds} root finds ({root_iterations} iterations), guards, heel strike, liftoff, "
        "bookkeeping": chunk_s - in_iterations - in_fixed,
    }
    for name, seconds in rows.items():
        print(f"| {name} | {1e3 * seconds:.2f} | {seconds / chunk_s:.0%} |")
    print(
        f"\nwithout the lockstep of the solver iterations, at most "
        f"{chunk_s / (chunk_s - lockstep):.2f}x the chunk's rate"
    )


if __name__ == "__main__":
    main()
