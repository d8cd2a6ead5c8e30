"""How an atlas's tracking spends its sub-steps, orbit by orbit, and what stopping earlier would save.

    python benchmarks/profile_tracking.py [--r0 0:0.16:41] [--trig -0.6:0.3:23] [--k 100] [--core N]

Runs ``tcaacg_jax.sweep`` in this process (one worker, no ``find_gait`` search), keeping the
inputs of every tracking queue (``attractors._track_batch``: step 1 of each wave, a neighbour's
orbit followed to each point by ``continuation.track_queue``), then tracks the orbits of every
queue again with ``track(..., record=True)``, which records each sub-step (the mu tried, whether
its correction converged, its Newton iterations). It reports the orbits tracked and arrived, the
sub-steps and failed sub-steps per orbit, and, exactly from the records (a rule that stops an
orbit earlier truncates its sub-steps and changes none before), what such rules would save and
lose:

- the lane evaluations of G^P and its Jacobian the queues run: per queue, its lanes times the
  ticks of its schedule (each lane evaluates once per tick and takes the next orbit of the queue
  when its own finishes, so the queue ends when its last orbit does), times the period;
- the arrivals lost (such a point is left to the walks of step 2 instead).

What limits tracking, and so the figure: the sub-steps of orbits that arrive late and of those
that never do; each sub-step costs up to 6 evaluations (the predictor and at most 5 Newton
iterations) of G^P. Run it on a warm cache (``TCAACG_CACHE``), or it is mostly compilation.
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


def schedule(evaluations, lanes):
    """Ticks of a queue whose orbits need ``evaluations`` each, ``lanes`` at a time, a lane taking
    the next orbit as soon as its own has finished (``continuation.track_queue``)."""
    free = np.zeros(min(lanes, len(evaluations)), np.int64)
    for e in evaluations:
        free[np.argmin(free)] += e
    return int(free.max())


def lane_evaluations(queues, rule=None):
    """(lane evaluations of all queues, times the period, and arrivals lost) under ``rule``
    (None: as run)."""
    total, lost = 0, 0
    for b in queues:
        needed = []
        for i in range(len(b["tries"])):
            n = b["tries"][i]
            stop = n if rule is None else stop_at(rule, b["converged"][i, :n], b["target"][i, :n])
            needed.append(int(b["evaluations"][i, :stop].sum()))
            lost += int(b["arrived"][i] and stop < n)
        total += schedule(needed, b["lanes"]) * b["lanes"] * b["period"]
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
    captured, run_queue = [], attractors._track_batch

    def keep_inputs(qs, p_src, p_tgt, n, period, config, lanes):
        out = run_queue(qs, p_src, p_tgt, n, period, config, lanes)
        captured.append((qs, p_src, p_tgt, int(n), int(period), config, lanes, np.asarray(out[0])[:n]))
        return out

    attractors._track_batch = keep_inputs  # looked up as a module global at each call
    t = time.perf_counter()
    ds = tc.sweep({"r0": axis(args.r0), "trig": axis(args.trig)}, {"k": args.k}, search=False, progress=False)
    print(breakdown_line(breakdown(ds)))
    print(
        f"atlas {args.r0} x {args.trig} at k = {args.k:g}: {time.perf_counter() - t:.1f} s, {len(captured)} tracking queues"
    )

    recorded = {}
    queues = []
    for qs, p_src, p_tgt, n, period, config, lanes, arrived in captured:
        if (period, config) not in recorded:
            one = lambda q, a, b, period=period, config=config: track(q, a, b, period, config, record=True)  # noqa: E731
            recorded[period, config] = jax.jit(jax.vmap(one))
        # The whole padded queue, so that one program per period serves every queue; its first n rows.
        c, log = jax.tree_util.tree_map(lambda x, n=n: x[:n], recorded[period, config](jnp.asarray(qs), p_src, p_tgt))
        queues.append(
            dict(
                period=int(period),
                lanes=int(lanes),
                arrived=np.asarray(c.converged),
                tries=np.asarray(log.target > 0).sum(axis=1),  # every sub-step tries a mu > 0
                converged=np.asarray(log.converged),
                target=np.asarray(log.target),
                # A correction evaluates G^P and its Jacobian once, then once per iteration.
                evaluations=np.where(np.asarray(log.target) > 0, np.asarray(log.iterations) + 1, 0),
            )
        )
        differ = int(np.sum(np.asarray(c.converged) != arrived))
        if differ:
            # Corrections that converge in exactly ``quick`` iterations sit on a knife edge, which
            # the rounding of another batching can tip.
            print(f"note: re-run with the record, {differ} of a queue's {n} orbits arrived otherwise than in the atlas")
    arrived = np.concatenate([b["arrived"] for b in queues])
    tries = np.concatenate([b["tries"] for b in queues])
    failures = np.concatenate([b["tries"] - b["converged"].sum(axis=1) for b in queues])
    print(f"orbits tracked: {len(arrived)}, arrived: {int(arrived.sum())}")
    print(f"  sub-steps of those that arrived (count: orbits): {histogram(tries[arrived])}")
    print(f"  sub-steps of those that did not: {histogram(tries[~arrived])}")
    print(f"  failed sub-steps of those that arrived: {histogram(failures[arrived])}")
    print(f"  failed sub-steps of those that did not: {histogram(failures[~arrived])}")
    base, _ = lane_evaluations(queues)
    needed = sum(int(b["evaluations"].sum()) * b["period"] for b in queues)
    print(f"lane evaluations of G^P (x period): {base}, of which the orbits needed {needed} ({needed / base:.0%})")
    print("| rule | lane evaluations | arrivals lost |")
    print("|---|---|---|")
    for name, rule in RULES:
        total, lost = lane_evaluations(queues, rule)
        print(f"| {name} | {total / base:.2f}x | {lost} of {int(arrived.sum())} |")


if __name__ == "__main__":
    main()
