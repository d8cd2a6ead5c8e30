"""Compile time, load time and run time of the map's programs under XLA:CPU's code generators: the
elemental emitters the package asks for (``hybrid/programs.py``) against XLA's default fusion
emitters, against LLVM at optimisation level 0, and the code in one piece (no parallel codegen
split), as per-program compiler options, each variant in a fresh process pinned to one core, without the persistent compilation
cache. Load time is what a later process pays to deserialise the compiled code
(``jax.experimental.serialize_executable``, as the saved programs' code is loaded), best of 3.

    python benchmarks/bench_compile.py [--core 0] [--repeats 1]

Programs (the building blocks of every analysis): ``step+jacobian``, one step of the map from 16
states near p2's gait with its Jacobian by forward mode (``batches.linearised_steps``'s body, the
largest program of Newton, the attractor search and tracking), and ``step``, one step from 128.
Tracing and lowering (Python) do not depend on the options and are reported apart. What limits
the figure: LLVM's code generation for the ~500 kernels XLA makes of each program (the fusion
emitters' kernels take twice as long to generate); run times are for the whole batch, best of 5.
The results column is the sum of the outputs, to show how far the variants' rounding differs.
"""

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

VARIANTS = {  # name: compiler options, over the XLA_FLAGS the package's import sets
    "XLA's default (fusion emitters)": {"xla_cpu_use_fusion_emitters": True},
    "package (elemental emitters)": {},
    "elemental, LLVM optimisation level 0": {"xla_backend_optimization_level": 0},
    "elemental, in one piece": {"xla_cpu_parallel_codegen_split_count": 1},
}
PROGRAMS = {"step+jacobian": 16, "step": 128}


def child(program: str, variant: str, core: int) -> dict:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from pinning import pin_to_one_core

    pin_to_one_core(core)
    os.environ["TCAACG_SAVED_PROGRAMS"] = "0"
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import numpy as np

    import tcaacg_jax as tc
    from tcaacg_jax.hybrid.poincare import DEFAULT_CONFIG, step

    jax.config.update("jax_compilation_cache_dir", None)
    options = VARIANTS[variant]
    n = PROGRAMS[program]
    p = tc.Params(k=100.0, r0=0.11, trig=-0.25)
    batched = lambda x: jnp.broadcast_to(jnp.asarray(x), (n,)) if eqx.is_array_like(x) and not isinstance(x, str) else x
    ps = jax.tree_util.tree_map(batched, p)
    qs = np.array([1.30770182, 0.55011335, 0.75107535]) + 1e-3 * np.random.default_rng(0).standard_normal((n, 3))

    def one(q, p):
        if program == "step":
            return step(q, p, DEFAULT_CONFIG)[0]
        return jax.jacfwd(lambda q: (step(q, p, DEFAULT_CONFIG)[0],) * 2, has_aux=True)(q)

    start = time.perf_counter()
    lowered = jax.jit(jax.vmap(one), compiler_options=options).lower(qs, ps)
    lowered_at = time.perf_counter()
    compiled = lowered.compile()
    compiled_at = time.perf_counter()
    out = jax.block_until_ready(compiled(qs, ps))
    runs = []
    for _ in range(5):
        t = time.perf_counter()
        jax.block_until_ready(compiled(qs, ps))
        runs.append(time.perf_counter() - t)
    total = float(sum(np.sum(np.asarray(x)) for x in jax.tree_util.tree_leaves(out)))
    from jax.experimental import serialize_executable

    payload = serialize_executable.serialize(compiled)
    loads = []
    for _ in range(3):
        t = time.perf_counter()
        serialize_executable.deserialize_and_load(*payload)
        loads.append(time.perf_counter() - t)
    return dict(lower=lowered_at - start, compile=compiled_at - lowered_at, load=min(loads), run=min(runs), total=total)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--core", type=int, default=0, help="the CPU core to pin each process to")
    parser.add_argument("--repeats", type=int, default=1, help="fresh processes per variant (the best is shown)")
    parser.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(*args.child, args.core)))
        return
    print(f"one core (CPU {args.core}), a fresh process per variant, no persistent compilation cache")
    print(
        "| program | variant | trace + lower | XLA compile | compile vs default | load | load vs default "
        "| run (batch) | run vs default | sum of outputs |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for program, n in PROGRAMS.items():
        base = None
        for variant in VARIANTS:
            rows = []
            for _ in range(args.repeats):
                cmd = [sys.executable, __file__, "--core", str(args.core), "--child", program, variant]
                done = subprocess.run(cmd, capture_output=True, text=True, check=True)
                rows.append(json.loads(done.stdout.strip().splitlines()[-1]))
            r = {key: min(row[key] for row in rows) for key in ("lower", "compile", "load", "run")} | {
                "total": rows[0]["total"]
            }
            base = base or r
            print(
                f"| {program}, {n} walkers | {variant} | {r['lower']:.1f} s | {r['compile']:.1f} s | "
                f"{r['compile'] / base['compile']:.2f}x | {r['load']:.2f} s | {r['load'] / base['load']:.2f}x | "
                f"{1e3 * r['run']:.1f} ms | {r['run'] / base['run']:.2f}x | "
                f"{r['total']:.12e} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
