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


def _add_param_flags(parser, ranges=False):
    kind = _value_or_range if ranges else float
    for flag, (_, text) in PARAM_FLAGS.items():
        parser.add_argument(flag, type=kind, default=None, help=text + (" or a range start:stop:count" if ranges else ""))
    parser.add_argument("--mode", choices=["spring", "impulsive", "passive"], default="spring", help="pushoff mode")


def _value_or_range(text):
    """A number, or ``start:stop:count`` for ``count`` evenly spaced values."""
    parts = text.split(":")
    if len(parts) == 1:
        return float(text)
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected a number or start:stop:count, got {text!r}")
    import numpy as np

    start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
    if count < 1:
        raise argparse.ArgumentTypeError(f"count must be >= 1 in {text!r}")
    return np.linspace(start, stop, count)


def _param_values(args):
    values = {field: getattr(args, flag[2:].replace("-", "_")) for flag, (field, _) in PARAM_FLAGS.items()}
    return {k: v for k, v in values.items() if v is not None}


def _params(args):
    from .params import Params

    return Params(mode=args.mode, **_param_values(args))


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


DEFAULT_ATLAS = {"r0": "0.09:0.13:5", "trig": "-0.35:-0.15:5"}


def _atlas(args):
    import numpy as np

    from .atlas import sweep

    values = _param_values(args)
    axes = {k: v for k, v in values.items() if np.ndim(v) == 1}
    if not axes:
        axes = {k: _value_or_range(v) for k, v in DEFAULT_ATLAS.items()}
    scalars = {k: v for k, v in values.items() if k not in axes}
    ds = sweep(axes, scalars, mode=args.mode, workers=args.workers, store=args.store, n_iter=args.iter,
               chunk_size=args.chunk, log=lambda line: print(line, file=sys.stderr))
    ds.to_netcdf(args.output)
    ok = int(np.sum(ds["status"].values == 0))
    print(f"{ok} of {ds['status'].size} points walk; written to {args.output}")
    return 0


def _plot(args):
    import xarray as xr

    from .figures import fig3_samples, paper_points
    from .plotting import plot_atlas, plot_metric

    ds = xr.load_dataset(args.atlas)
    if args.metric is None:
        plot_atlas(ds, samples=() if args.no_insets else fig3_samples(ds), path=args.output)
    else:
        points = paper_points(ds) if ds["status"].dims == ("r0", "trig") else {}
        plot_metric(ds, args.metric, points, path=args.output)
        for name, (r0, trig, speed, mcot) in points.items():
            print(f"{name}: r0 {r0:g} m, trig {trig:g} rad: speed {speed:.4f} m/s, mCoT {mcot:.4f}")
    print(f"figure written to {args.output}")
    return 0


def _figures(args):
    from .paper_figures import make_figures

    given = {name: getattr(args, f"atlas_{name}") for name in ("k100", "k300", "impulsive", "basins_k100")}
    numbers = make_figures(args.out, args.resolution, {k: v for k, v in given.items() if v}, workers=args.workers,
                           log=lambda line: print(line, file=sys.stderr))
    print(json.dumps(numbers, indent=2))
    return 0


def _optimise(args):
    import numpy as np

    from .gait import find_gait
    from .optimise import OptimiseSettings, OptStatus, optimise

    vary = tuple(v.strip() for v in args.vary.split(",") if v.strip())
    fields = {field for field, _ in PARAM_FLAGS.values()}
    if not vary or not set(vary) <= fields:
        raise ValueError(f"--vary takes Params fields from {sorted(fields)}, got {args.vary!r}")
    if (args.objective == "speed" and args.min_speed is not None) or (args.objective == "mcot" and args.max_mcot is not None):
        raise ValueError("--max-mcot goes with --objective speed, --min-speed with --objective mcot")
    bound = args.max_mcot if args.objective == "speed" else args.min_speed
    if bound is None:
        bound = np.inf if args.objective == "speed" else 0.0
    bounds = {}
    for item in filter(None, (args.bounds or "").split(",")):
        name, _, values = item.partition("=")
        lo, _, hi = values.partition(":")
        try:
            bounds[name.strip()] = (float(lo), float(hi))
        except ValueError:
            raise ValueError(f"--bounds takes NAME=LO:HI[,NAME=LO:HI...], got {item!r}") from None
    params = _params(args)
    if args.q0 is None:
        gait = find_gait(params)
        if gait.status != "ok" or gait.period != 1:
            print(f"no stable period-1 gait at the start to optimise from ({gait.search}); pass --q0", file=sys.stderr)
            return 1
        q0 = np.array(gait.fixed_point)
    else:
        q0 = np.array([float(x) for x in args.q0.split(",")])
    result = optimise(params, q0, args.objective, bound, vary, margin=args.margin, bounds=bounds, settings=OptimiseSettings(max_evals=args.max_evals))
    out = result.as_dicts()[0]
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{out['status']} after {out['evaluations']} map-gradient evaluations ({out['steps']} steps)")
        print("  optimum: " + ", ".join(f"{n} = {v:.6g}" for n, v in out["optimum"].items()))
        if out["speed"] is not None:
            q = ", ".join(f"{x:.8f}" for x in out["fixed_point"])
            print(f"  speed            = {out['speed']:.6f} m/s")
            print(f"  mCoT             = {out['mcot']:.6f}")
            print(f"  max |eigenvalue| = {out['max_abs_eig']:.6f}  (required <= {1 - args.margin:g})")
            print(f"  fixed point [theta_s', theta_n, theta_n'] = [{q}]")
    failed = {OptStatus.INFEASIBLE, OptStatus.NO_GAIT}
    return 1 if int(result.status[0]) in failed else 0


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

    sweep = sub.add_parser("atlas", help="gaits over a grid of one or two parameters (paper Fig. 3) to a netCDF file")
    _add_param_flags(sweep, ranges=True)
    sweep.add_argument("-o", "--output", default="atlas.nc", help="netCDF file to write (default atlas.nc)")
    sweep.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="worker processes (default: one per core; 1 = in this process)")
    sweep.add_argument("--chunk", type=int, default=128, help="points per vmapped chunk (default 128)")
    sweep.add_argument("--iter", type=int, default=120, help="map iterations before deciding the period (default 120)")
    sweep.add_argument("--store", default=None, help="folder for finished chunks: a rerun resumes from it")
    sweep.set_defaults(run=_atlas)

    plot = sub.add_parser("plot", help="plot an atlas file (paper Fig. 3): period regions, R2/R3 boundaries, force insets")
    plot.add_argument("atlas", help="netCDF file written by tcaacg atlas")
    plot.add_argument("-o", "--output", default="atlas.png", help="figure file (png or pdf)")
    plot.add_argument("--no-insets", action="store_true", help="leave out the force insets of sample gaits (a)-(d)")
    plot.add_argument("--metric", choices=["speed", "mcot"], default=None, help="plot this metric of the stable gaits (paper Fig. 4) with p1, p2, p3")
    plot.set_defaults(run=_plot)

    figs = sub.add_parser("figures", help="compute what is missing and write the paper's Figs. 3-6 (PNG and PDF) and numbers.json")
    figs.add_argument("--out", default="figs", help="folder for the figures and the atlases they need (default figs)")
    figs.add_argument("--resolution", choices=["small", "paper"], default="small",
                      help="atlas grids: small (default, minutes) or paper (0.001 m x 0.01 rad, hours on 2 cores)")
    for name in ("k100", "k300", "impulsive", "basins-k100"):
        figs.add_argument(f"--atlas-{name}", default=None, metavar="FILE.nc", help=f"reuse this saved {name} atlas")
    figs.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes per atlas (default: one per core)")
    figs.set_defaults(run=_figures)

    opt = sub.add_parser(
        "optimise",
        help="gradient-based design: fastest gait under an mCoT cap, or cheapest above a speed (exit 1: infeasible or no gait)",
    )
    _add_param_flags(opt)
    opt.add_argument("--objective", choices=["speed", "mcot"], required=True, help="maximise speed, or minimise mCoT")
    opt.add_argument("--max-mcot", type=float, default=None, help="mCoT cap for --objective speed (default: none)")
    opt.add_argument("--min-speed", type=float, default=None, help="least speed [m/s] for --objective mcot (default: none)")
    opt.add_argument("--vary", default="trig", help="comma-separated fields to optimise, e.g. trig,r0,k (default trig)")
    opt.add_argument("--margin", type=float, default=0.05, help="stability margin: max |eigenvalue| <= 1 - margin (default 0.05)")
    opt.add_argument("--bounds", default=None, help="box bounds NAME=LO:HI[,...] (defaults: trig=-0.6:0.3, r0=0:0.16, k=20:500)")
    opt.add_argument("--q0", default=None, help="start fixed point 'thetadot_s,theta_n,thetadot_n' (default: found as in walk)")
    opt.add_argument("--max-evals", type=int, default=300, help="budget of map-gradient evaluations (default 300)")
    opt.add_argument("--json", action="store_true", help="print one JSON object")
    opt.set_defaults(run=_optimise)
    return parser


def _join_negative_values(argv):
    """``--trig -0.6:0.3:91`` -> ``--trig=-0.6:0.3:91``: argparse takes a value that starts
    with '-' for an option unless it is a plain negative number."""
    out, i = [], 0
    while i < len(argv):
        token = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else ""
        if token in PARAM_FLAGS and nxt[:1] == "-" and nxt[1:2] in set("0123456789."):
            out.append(f"{token}={nxt}")
            i += 2
        else:
            out.append(token)
            i += 1
    return out


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(_join_negative_values(argv))
    _enable_compilation_cache()
    try:
        return args.run(args)
    except ValueError as err:
        print(f"tcaacg: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
