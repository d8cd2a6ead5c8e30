"""How an atlas's tracking spends its sub-steps, orbit by orbit, and what stopping earlier would save.

    python benchmarks/profile_tracking.py [--r0 0:0.16:41] [--trig -0.6:0.3:23] [--k 100] [--core N]

Runs ``tcaacg_jax.sweep`` in this process (one worker, no ``find_gait`` search), keeping the
inputs of every tracking block (``attractors._track_batch``: step 1 of each wave, a neighbour's
orbit followed to each point by ``continuation.track``), then tracks every block again with
``track(..., record=True)``, which records each sub-step (the mu tried, whether its correction
converged, its Newton iterations). It reports the orbits tracked and arrived, the sub-steps and
failed sub-steps per orbit, and, exactly from the records (a rule that stops an orbit earlier
truncates its sub-steps and changes none before), what such rules would save and lose:

- the Newton evaluations (G^P and its Jacobian) the blocks run in lockstep: per block, the sum
  over its sub-steps of the largest member's evaluations, times the period (a vmapped ``while_loop`` runs until its slowest
  member is done, each correction until its slowest member has converged or given up);
- the arrivals lost (such a point is left to the walks of step 2 instead).

What limits tracking, and so the figure: the sub-steps of orbits that arrive late and of those
that never do, in the same blocks; each sub-step costs up to 5 forward-mode Newton iterations
of G^P. Run it on a warm cache (``TCAACG_CACHE``), or it is mostly compilation.
"""

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from profile_atlas import axis  # noqa: E402  (the grid flags as profile_atlas.py reads them)

RULES = (
    [("at most %d sub-steps" % t, ("tries", t)) for t in (8, 12, 16)]
    + [("stop after %d failed sub-steps" % f, ("failures", f)) for f in (4, 8, 12)]
    + [
        (f"stop once mu gained < {x} over {w} sub-steps", ("stagnation", w, x))
        for w, x in ((4, 0.01), (6, 0.01), (6, 0.03), (8, 0.03))
    ]
)


def stop_at(rule, converged, target):
    """How many sub-steps a member makes under ``rule`` (its record: ``converged``, ``target``)."""
    n = len(converged)
    if rule[0] == "tries":
        return min(n, rule[1])
    if rule[0] == "failures":
        hit = np.flatnonzero(np.cumsum(~converged) >= rule[1])
        return int(hit[0]) + 1 if len(hit) else n
    _, w, x = rule
    mu = np.maximum.accumulate(np.where(converged, target, 0.0))  # mu reached after each sub-step
    for t in range(w, n):
        if mu[t] - mu[t - w] < x:
            return t + 1
    return n


def lockstep(blocks, rule=None):
    """(lockstep Newton evaluations of all blocks, padding included, and arrivals lost) under
    ``rule`` (None: as run)."""
    total, lost = 0, 0
    for b in blocks:
        its = b["evaluations"].copy()
        for i in range(len(its)):
            n = b["tries"][i]
            stop = n if rule is None else stop_at(rule, b["converged"][i, :n], b["target"][i, :n])
            its[i, stop:] = 0
            lost += int(b["real"][i] and b["arrived"][i] and stop < n)
        total += int(its.max(axis=0).sum()) * b["period"]
    return total, lost


def histogram(values):
    counts = np.bincount(values)
    return ", ".join(f"{v}: {c}" for v, c in enumerate(counts) if c)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--r0", default="0:0.16:41")
    ap.add_argument("--trig", default="-0.6:0.3:23")
    ap.add_argument("--k", type=float, default=100.0)
    ap.add_argument("--core", type=int, default=None, help="pin to this core, XLA to one thread")
    args = ap.parse_args()
    if args.core is not None:
        from pinning import pin_to_one_core

        print(pin_to_one_core(args.core))

    import jax
    import jax.numpy as jnp

    import tcaacg_jax as tc
    from tcaacg_jax.analysis import attractors
    from tcaacg_jax.analysis.atlas import breakdown, breakdown_line
    from tcaacg_jax.analysis.continuation import track

    if os.environ.get("TCAACG_CACHE"):
        jax.config.update("jax_compilation_cache_dir", os.environ["TCAACG_CACHE"])
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    captured, run_block, make_blocks, real = [], attractors._track_batch, attractors.blocks, [0]

    def counted_blocks(index, size):
        # A block's last rows can be padding (copies of its first): its real rows are counted.
        for rows, padded in make_blocks(index, size):
            real[0] = len(rows)
            yield rows, padded

    def keep_inputs(qs, p_src, p_tgt, period, config):
        out = run_block(qs, p_src, p_tgt, period, config)
        captured.append((qs, p_src, p_tgt, period, config, np.asarray(out[0]), real[0]))
        return out

    # Both looked up as module globals at each call; tracking calls its block right after each yield.
    attractors._track_batch, attractors.blocks = keep_inputs, counted_blocks
    t = time.perf_counter()
    ds = tc.sweep({"r0": axis(args.r0), "trig": axis(args.trig)}, {"k": args.k}, search=False, progress=False)
    print(breakdown_line(breakdown(ds)))
    print(
        f"atlas {args.r0} x {args.trig} at k = {args.k:g}: {time.perf_counter() - t:.1f} s, {len(captured)} tracking blocks"
    )

    recorded = {}
    blocks = []
    for qs, p_src, p_tgt, period, config, arrived, n_real in captured:
        if (period, config) not in recorded:
            one = lambda q, a, b, period=period, config=config: track(q, a, b, period, config, record=True)  # noqa: E731
            recorded[period, config] = jax.jit(jax.vmap(one))
        c, log = recorded[period, config](jnp.asarray(qs), p_src, p_tgt)
        converged = np.asarray(log.converged)
        tries = np.asarray(log.target > 0).sum(axis=1)  # every sub-step tries a mu > 0
        blocks.append(
            dict(
                period=int(period),
                real=np.arange(len(qs)) < n_real,
                arrived=np.asarray(c.converged),
                tries=tries,
                converged=converged,
                target=np.asarray(log.target),
                # A correction evaluates G^P and its Jacobian once, then once per iteration.
                evaluations=np.where(np.asarray(log.target) > 0, np.asarray(log.iterations) + 1, 0),
            )
        )
        if not np.array_equal(np.asarray(c.converged), arrived):
            print("warning: a block re-run with the record arrived elsewhere than in the atlas")
    real = np.concatenate([b["real"] for b in blocks])
    arrived = np.concatenate([b["arrived"] for b in blocks])[real]
    tries = np.concatenate([b["tries"] for b in blocks])[real]
    failures = np.concatenate([b["tries"] - b["converged"].sum(axis=1) for b in blocks])[real]
    print(
        f"orbits tracked: {len(arrived)} (and {int(np.sum(~real))} copies padding the blocks), arrived: {int(arrived.sum())}"
    )
    print(f"  sub-steps of those that arrived (count: orbits): {histogram(tries[arrived])}")
    print(f"  sub-steps of those that did not: {histogram(tries[~arrived])}")
    print(f"  failed sub-steps of those that arrived: {histogram(failures[arrived])}")
    print(f"  failed sub-steps of those that did not: {histogram(failures[~arrived])}")
    base, _ = lockstep(blocks)
    print(f"Newton evaluations in lockstep (x period): {base}")
    print("| rule | lockstep evaluations | arrivals lost |")
    print("|---|---|---|")
    for name, rule in RULES:
        total, lost = lockstep(blocks, rule)
        print(f"| {name} | {total / base:.2f}x | {lost} of {int(arrived.sum())} |")


if __name__ == "__main__":
    main()
