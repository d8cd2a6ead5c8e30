"""Where an atlas's time goes: wall seconds in each of its vmapped block programs.

    python benchmarks/profile_atlas.py [--r0 0:0.16:41] [--trig -0.6:0.3:23] [--k 100] [--out FILE.nc]

Runs ``tcaacg_jax.sweep`` in this process (one worker, no ``find_gait`` search) and times every
call of the programs an atlas's chunks run: ``_track_batch`` (step 1 of a wave: the
neighbour's orbit followed to each point, ``continuation.track_queue``), then step 2,
``attractors_batch``: ``batches.linearised_steps`` (a step and its Jacobian: Newton's passes, the
walks' starts and DG^P), ``batches._walk_queue`` (the walks and the polish's steps) and the small
linear-algebra programs between them. The first
call of each program is reported apart (it loads or compiles it); later first calls of the same
program at another shape are not told apart, so
run it twice with the same ``TCAACG_CACHE`` and read the second, warm, run. The rest of the wall
time is the seed search, the host's bookkeeping between chunks and the programs not timed.
Pin it to one core (``taskset -c 0``) for per-core figures.
"""

import argparse
import collections
import os
import time

import numpy as np

PROGRAMS = (  # (module of tcaacg_jax.analysis, program)
    ("attractors", "_track_batch"),
    ("batches", "_walk_queue"),
    ("batches", "linearised_steps"),
    ("batches", "_newton_passes"),
    ("batches", "_newton_results"),
    ("attractors", "_period_one_attractors"),
    ("attractors", "_leave_starts"),
    ("attractors", "_products"),
    ("attractors", "_chord_steps"),
    ("attractors", "_orbit_attractors"),
)


def axis(text):
    lo, hi, n = text.split(":")
    return np.linspace(float(lo), float(hi), int(n))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--r0", default="0:0.16:41")
    ap.add_argument("--trig", default="-0.6:0.3:23")
    ap.add_argument("--k", type=float, default=100.0)
    ap.add_argument("--out", default=None, help="save the atlas dataset here (netCDF)")
    args = ap.parse_args()

    import jax

    import tcaacg_jax as tc
    from tcaacg_jax import analysis
    from tcaacg_jax.analysis.atlas import breakdown, breakdown_line

    if os.environ.get("TCAACG_CACHE"):
        jax.config.update("jax_compilation_cache_dir", os.environ["TCAACG_CACHE"])
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    spent, calls, first = collections.Counter(), collections.Counter(), {}

    def timed(name, fn):
        def call(*args, **kwargs):
            t = time.perf_counter()
            out = jax.block_until_ready(fn(*args, **kwargs))
            seconds = time.perf_counter() - t
            if name in first:
                spent[name] += seconds
            else:
                first[name] = seconds
            calls[name] += 1
            return out

        return call

    for module, name in PROGRAMS:  # looked up as module globals at each call
        module = getattr(analysis, module)
        setattr(module, name, timed(name, getattr(module, name)))
    t = time.perf_counter()
    ds = tc.sweep({"r0": axis(args.r0), "trig": axis(args.trig)}, {"k": args.k}, search=False, progress=False)
    wall = time.perf_counter() - t
    print(breakdown_line(breakdown(ds)))
    print(f"atlas {args.r0} x {args.trig} at k = {args.k:g}: {ds['status'].size} points in {wall:.1f} s wall")
    for _, name in PROGRAMS:
        print(
            f"  {name}: {spent[name]:.1f} s over {calls[name] - 1} calls after the first ({first.get(name, 0):.1f} s)"
        )
    rest = wall - sum(spent.values()) - sum(first.values())
    print(f"  the rest (seed search, bookkeeping, other programs): {rest:.1f} s")
    if args.out:
        ds.to_netcdf(args.out)


if __name__ == "__main__":
    main()
