"""The ``tcaacg`` command line."""

import argparse
import json
import os
import sys
from pathlib import Path


def _enable_compilation_cache():
    # Equinox's runtime checks are host callbacks, which JAX cannot cache; as NaNs they can.
    os.environ.setdefault("EQX_ON_ERROR", "nan")
    import jax

    cache = Path(os.environ.get("TCAACG_CACHE", Path.home() / ".cache" / "tcaacg_jax" / "jax"))
    jax.config.update("jax_compilation_cache_dir", str(cache))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


PARAM_FLAGS = {
    # flag: (Params field, help)
    "--m-b": ("m_b", "hip mass m_b [kg] (default 1)"),
    "--l": ("l", "leg length l [m] (default 1)"),
    "--g": ("g", "gravity g [m/s^2] (default 9.81)"),
    "--b": ("b", "swing-leg mass distance from the hip b [m], 0 < b <= l (default 0.5)"),
    "--k": ("k", "ankle spring stiffness k [N/m] (default 100)"),
    "--r0": ("r0", "spring precompression r0 [m], 0 <= r0 < l (default 0.11)"),
    "--trig": ("trig", "trigger angle theta_trig [rad]: enabled once -theta_s < trig (default -0.25)"),
    "--slope": ("slope", "downhill slope gamma [rad] (default 0)"),
    "--energy": ("energy", "energy per step E of the impulsive pushoff [J] (default 0)"),
}


def _add_param_flags(parser):
    for flag, (_, text) in PARAM_FLAGS.items():
        parser.add_argument(flag, type=float, default=None, help=text)
    parser.add_argument("--mode", choices=["spring", "impulsive", "passive"], default="spring", help="pushoff mode")


def _params(args):
    from .params import Params

    values = {field: getattr(args, flag[2:].replace("-", "_")) for flag, (field, _) in PARAM_FLAGS.items()}
    return Params(mode=args.mode, **{k: v for k, v in values.items() if v is not None})


def _walk(args):
    import numpy as np

    from .gait import find_gait
    from .simulate import stride

    params = _params(args)
    q0 = None if args.q0 is None else np.array([float(x) for x in args.q0.split(",")])
    gait = find_gait(params, q0=q0, n_steps=args.steps, grid=args.grid)
    out = gait.as_dict()
    if args.json:
        print(json.dumps(out))
    else:
        _print_gait(out)
    if args.plot:
        if gait.status != "ok":
            print(f"no gait: nothing to plot to {args.plot}", file=sys.stderr)
        else:
            from .plotting import plot_stride

            s = stride(np.array(gait.fixed_point), params)
            title = f"k={float(params.k):g} N/m, r0={float(params.r0):g} m, trig={float(params.trig):g} rad ({gait.pushoff_class})"
            plot_stride(s, title=title, path=args.plot)
            if not args.json:
                print(f"stride plot written to {args.plot}")
    return 0 if gait.status == "ok" else 1


def _print_gait(out):
    if out["status"] != "ok":
        print(f"no gait found ({out['search']})")
        return
    q = ", ".join(f"{x:.8f}" for x in out["fixed_point"])
    print(f"gait: period {out['period']}  ({out['search']})")
    print(f"  fixed point [theta_s', theta_n, theta_n'] = [{q}]")
    print(f"  max |eigenvalue| = {out['max_abs_eig']:.6f}  ({'stable' if out['max_abs_eig'] < 1 else 'unstable'})")
    print(f"  speed            = {out['speed']:.6f} m/s")
    print(f"  mCoT             = {out['mcot']:.6f}")
    print(f"  step length      = {out['step_length']:.6f} m")
    print(f"  step time        = {out['step_time']:.6f} s")
    print(f"  pushoff class    = {out['pushoff_class']}")


def build_parser():
    parser = argparse.ArgumentParser(prog="tcaacg", description="The TC-AACG compass-gait walker (JAX).")
    sub = parser.add_subparsers(dest="command", required=True)
    walk = sub.add_parser("walk", help="find the walker's gait and print it")
    _add_param_flags(walk)
    walk.add_argument("--q0", default=None, help="start state 'thetadot_s,theta_n,thetadot_n' (default: a typical one)")
    walk.add_argument("--steps", type=int, default=150, help="steps to walk before deciding (default 150)")
    walk.add_argument("--grid", type=int, default=7, help="coarse search: grid^3 starts (default 7)")
    walk.add_argument("--json", action="store_true", help="print one JSON object")
    walk.add_argument("--plot", default=None, metavar="FILE.png", help="save the stride plot")
    walk.set_defaults(run=_walk)
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    _enable_compilation_cache()
    try:
        return args.run(args)
    except ValueError as err:
        print(f"tcaacg: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
