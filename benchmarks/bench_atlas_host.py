"""The atlas's host side at 10^4-10^6 points: its own time and memory, with the result grids in
the process and in a store, its chunks answered by a rule (``tests/atlas_standin.py``) so that
what is measured is the host alone (waves, chunks, the store, the grids), not the solver.

    python benchmarks/bench_atlas_host.py [--sizes 100,316,1000] [--store-sizes 100,316]

For each ``N`` an N x N grid of (r0, trig) with a band without gaits (so a bridging wave) and
the search, in chunks of 128: the host's wall seconds, the peak of Python's traced allocations
(``tracemalloc``: numpy's arrays included, memory-mapped files not) in bytes a grid point, and
the process's peak RSS. The same-run baseline is the same sweep without a store (its grids in the
process). What limits the figure: without a store, the Python of each wave and chunk (the real
chunks take 0.1-10 s each, so this is never the atlas's bottleneck); with a store, writing and
fsyncing one file per chunk; the memory left with a store is the largest wave's indices and
states (about 100 bytes a point of it) and ``atlas.IN_FLIGHT`` chunks.
"""

import argparse
import resource
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from atlas_standin import StandIn  # noqa: E402

import tcaacg_jax as tc  # noqa: E402
from tcaacg_jax.analysis.atlas import atlas  # noqa: E402


def run(n: int, store) -> dict:
    axes = {"r0": np.linspace(0.0, 0.16, n), "trig": np.linspace(-0.35, -0.15, n)}
    tracemalloc.start()
    t = time.perf_counter()
    out = atlas(tc.Params(), axes, {(n // 2 + n // 5, n // 2): np.zeros(3)}, executor=StandIn(), store=store)
    seconds = time.perf_counter() - t
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert np.all(out["status"] >= 0)
    return {"seconds": seconds, "traced": peak / n**2, "walk": int(np.sum(out["status"] == tc.Status.OK))}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="100,316,1000", help="grid sides N (N x N points) without a store")
    ap.add_argument("--store-sizes", default="100,316", help="grid sides with a store (a file a chunk: slower)")
    args = ap.parse_args()
    import scipy.spatial  # noqa: F401 (imported by the first bridging wave; outside the measure)

    run(20, None)  # the imports a sweep makes once
    print("| points | store | host wall | host s per 10^4 points | traced peak (B a point) | peak RSS so far | walk |")
    print("|---|---|---|---|---|---|---|")
    for sizes, stored in ((args.sizes, False), (args.store_sizes, True)):
        for n in (int(s) for s in sizes.split(",") if s):
            with tempfile.TemporaryDirectory() as folder:
                r = run(n, folder if stored else None)
            rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
            print(
                f"| {n * n:,} | {'yes' if stored else 'no'} | {r['seconds']:.1f} s | {1e4 * r['seconds'] / n**2:.2f} s "
                f"| {r['traced']:.0f} | {rss:.2f} GiB | {r['walk']:,} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
