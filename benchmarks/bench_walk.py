"""``tcaacg walk`` as a user runs it: one process per command, from a cold and from a warm cache,
with the saved programs (``hybrid.programs.saved``, the default) and without them
(``TCAACG_SAVED_PROGRAMS=0``: JAX's compilation cache only, the baseline), measured in the same run.

    python benchmarks/bench_walk.py [--repeats 2]

Commands: p2 started at its own fixed point (``--q0``) and p2 from the default start (whose walk
takes off in its second step, so the coarse search of ``grid^3`` starts runs). Each configuration
gets a fresh cache folder: the first run is cold (trace, lower, compile), the next ones warm.
What limits the warm figure with saved programs: importing JAX and the package (~1.0 s,
``python -X importtime``) and XLA deserialising the compiled code of the programs, for the first
command the walk and Newton (1.2-1.4 s, ``cProfile``; docs/performance.md, "Start-up of one command").
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TCAACG = str(Path(sys.executable).with_name("tcaacg"))
P2 = ["--k", "100", "--r0", "0.11", "--trig", "-0.25"]
COMMANDS = {
    "walk at a known gait (--q0)": ["walk", *P2, "--q0", "1.30770182,0.55011335,0.75107535"],
    "walk from the default start": ["walk", *P2],
}


def run(argv, env):
    start = time.perf_counter()
    proc = subprocess.run([TCAACG, *argv], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"tcaacg {' '.join(argv)} failed: {proc.stderr}")
    return wall


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=2, help="warm runs per command (the best is reported)")
    args = parser.parse_args()
    print(f"{'command':30s} {'programs':22s} {'cold [s]':>9s} {'warm [s]':>9s}")
    for name, argv in COMMANDS.items():
        rows = {}
        for label, saved in (("compilation cache only", "0"), ("saved programs", "1")):
            with tempfile.TemporaryDirectory() as cache:
                env = {**os.environ, "TCAACG_CACHE": cache, "TCAACG_SAVED_PROGRAMS": saved}
                cold = run(argv, env)
                warm = min(run(argv, env) for _ in range(args.repeats))
            rows[label] = warm
            print(f"{name:30s} {label:22s} {cold:9.1f} {warm:9.1f}", flush=True)
        base, new = rows["compilation cache only"], rows["saved programs"]
        print(f"{'':30s} warm: {base / new:.1f}x faster with saved programs")


if __name__ == "__main__":
    main()
