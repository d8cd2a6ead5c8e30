"""The ``tcaacg`` command line."""

import argparse
import json
import math
import os
import re
import sys
import tempfile
from pathlib import Path

from .hybrid.files import write_atomically
from .model.params import MODES, PUSHOFF_TIMINGS


def _configure_process():
    """The command line's process settings: JAX's persistent compilation cache and matplotlib's
    file-only backend (the library itself never picks one). Equinox's runtime checks are NaNs in
    every process that imports ``tcaacg_jax`` (its ``__init__``), so the programs hold no host
    callbacks, which the persistent cache could not keep."""
    import jax

    # In the environment too: the atlas's spawned workers configure the same cache from it.
    cache = os.environ.setdefault("TCAACG_CACHE", str(Path.home() / ".cache" / "tcaacg_jax" / "jax"))
    jax.config.update("jax_compilation_cache_dir", cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    # Figures go to files: no window, no display needed (a user's MPLBACKEND wins).
    os.environ.setdefault("MPLBACKEND", "Agg")


# ----- checking what the user gave, before any computation ------------------------------------------
# Every mistake is a ``CliError``: one line ``tcaacg: error: FLAG-OR-PATH: what is wrong`` and exit
# status 2. The argparse types below reject bad values while the command line is parsed; the
# ``check_*`` functions check paths at the start of a command; ``save_output`` writes a result so
# that a failure at the end keeps it.


class CliError(Exception):
    """A user's mistake: ``subject`` (the flag or path) and what is wrong with it."""

    def __init__(self, subject, problem):
        super().__init__(f"{subject}: {problem}")


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are ``CliError`` (one line naming the flag) rather than usage
    text and ``SystemExit``, so that ``main`` reports every mistake the same way."""

    def error(self, message):
        for pattern, problem in (
            (r"argument (\S+): (.*)", None),
            (r"the following arguments are required: (.*)()", "required"),
            (r"unrecognized arguments: (.*)()", "unrecognized argument"),
        ):
            match = re.fullmatch(pattern, message, re.DOTALL)
            if match:
                raise CliError(match[1], problem or match[2])
        raise CliError(self.prog, message)


def finite_float(text):
    """A finite number (argparse type): text, NaN and inf are mistakes."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_int(text):
    """A whole number >= 1 (argparse type), for counts: workers, chunk sizes, iterations, steps."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value


def parse_state(text):
    """A liftoff state ``thetadot_s,theta_n,thetadot_n`` (argparse type for ``--q0``): a tuple of three
    finite numbers. Whether it lies on the Poincare section depends on the parameters: ``check_q0``."""
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3:
        raise argparse.ArgumentTypeError(
            f"expected 3 comma-separated numbers thetadot_s,theta_n,thetadot_n, got {text!r}"
        )
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected 3 finite numbers thetadot_s,theta_n,thetadot_n, got {text!r}")
    return values


def check_q0(q0, params, flag="--q0"):
    """The state ``q0`` (from ``parse_state``, or None) as an array, checked against the walker ``params``
    (``poincare.check_state``: on the Poincare section)."""
    if q0 is None:
        return None
    import numpy as np

    from .hybrid.poincare import check_state

    try:
        check_state(np.asarray(q0), params)
    except ValueError as err:
        raise CliError(flag, str(err)) from None
    return np.asarray(q0)


def _probe(flag, folder):
    """Raise CliError unless a new file can be made in ``folder`` (tried: permissions, read-only file
    systems and quotas all show)."""
    try:
        fd, name = tempfile.mkstemp(dir=folder, prefix=".tcaacg-probe-")
    except OSError as err:
        raise CliError(flag, f"cannot write in folder {folder} ({err.strerror})") from None
    os.close(fd)
    os.unlink(name)


def check_output_path(flag, path):
    """Raise CliError unless a file can be written at ``path``: its folder exists and takes new files,
    and ``path`` is neither a folder nor a file that cannot be overwritten. Returns ``Path(path)``."""
    target = Path(path)
    try:
        if not str(path):
            raise CliError(flag, "empty file name")
        if target.is_dir():
            raise CliError(flag, f"{path} is a folder; expected a file name")
        folder = target.parent
        if not folder.exists():
            raise CliError(flag, f"folder {folder} does not exist")
        if not folder.is_dir():
            raise CliError(flag, f"{folder} is not a folder")
        if target.exists() and not os.access(target, os.W_OK):
            raise CliError(flag, f"{path} exists and is not writable")
    except OSError as err:
        raise CliError(flag, f"{path}: {err.strerror}") from None
    _probe(flag, folder)
    return target


def check_figure_path(flag, path):
    """``check_output_path`` for a figure, whose suffix must also be a format matplotlib writes."""
    from matplotlib.backend_bases import FigureCanvasBase

    target = check_output_path(flag, path)
    formats = FigureCanvasBase.get_supported_filetypes()
    suffix = target.suffix.lower()[1:]
    if suffix and suffix not in formats:
        raise CliError(flag, f"matplotlib writes no .{suffix} files; use one of .{', .'.join(sorted(formats))}")
    return target


def check_folder(flag, path):
    """Raise CliError unless ``path`` is a writable folder or one that can be created (its nearest
    existing ancestor is a writable folder). Returns ``Path(path)``."""
    folder = Path(path)
    try:
        if not str(path):
            raise CliError(flag, "empty folder name")
        existing = folder
        while not existing.exists():
            existing = existing.parent
        if not existing.is_dir():
            raise CliError(flag, f"{existing} is a file, not a folder")
    except OSError as err:
        raise CliError(flag, f"{path}: {err.strerror}") from None
    _probe(flag, existing)
    return folder


def check_input_file(flag, path):
    """Raise CliError unless ``path`` is a file that can be read. Returns ``Path(path)``."""
    source = Path(path)
    try:
        if not source.exists():
            raise CliError(flag, f"{path} does not exist")
        if not source.is_file():
            raise CliError(flag, f"{path} is not a file")
        with open(source, "rb") as f:
            f.read(1)
    except OSError as err:
        raise CliError(flag, f"cannot read {path} ({err.strerror})") from None
    return source


NETCDF_MAGIC = (b"CDF\x01", b"CDF\x02", b"\x89HDF\r\n\x1a\n")  # netCDF classic, 64-bit offset, netCDF-4


def load_atlas(flag, path):
    """The atlas dataset in the netCDF file ``path`` (written by ``tcaacg atlas``), or CliError naming
    what is wrong: missing, unreadable, not netCDF, not an atlas."""
    source = check_input_file(flag, path)
    with open(source, "rb") as f:
        head = f.read(8)
    if not head.startswith(NETCDF_MAGIC):
        raise CliError(flag, f"{path} is not a netCDF file")
    import xarray as xr

    try:
        ds = xr.load_dataset(source)
    except (OSError, ValueError, RuntimeError) as err:
        raise CliError(flag, f"cannot read {path} as netCDF ({err})") from None
    if "status" not in ds or ds["status"].ndim not in (1, 2):
        raise CliError(flag, f"{path} is not an atlas written by tcaacg atlas (no 1-D or 2-D status variable)")
    return ds


def save_output(flag, path, write, note=""):
    """Write a result with ``write(file_name)`` to ``path`` so that a failure keeps it.

    The result goes to a temporary file beside ``path`` (same suffix, so writers that go by it
    work), which is renamed onto ``path`` once complete: ``path`` never holds half a file. If that
    fails (disk full, the folder gone), the result is written to the system's temporary folder and
    CliError says where (``note`` is added to the message, e.g. what else was kept)."""
    target = Path(path)
    try:
        write_atomically(target, write)
        return
    except (OSError, RuntimeError) as err:
        first = f"{type(err).__name__}: {err}"
    try:
        fd, name = tempfile.mkstemp(prefix=f"{target.stem}-", suffix=target.suffix)
        os.close(fd)
        write(name)
    except (OSError, RuntimeError) as err:
        where = tempfile.gettempdir()
        raise CliError(flag, f"could not write {path} ({first}), nor a copy in {where} ({err}){note}") from None
    raise CliError(flag, f"could not write {path} ({first}); the result is in {name}{note}")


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
    kind = _value_or_range if ranges else finite_float
    for flag, (_, text) in PARAM_FLAGS.items():
        extra = " or a range start:stop:count (start < stop)" if ranges else ""
        parser.add_argument(flag, type=kind, default=None, help=text + extra)
    parser.add_argument("--mode", choices=MODES, default="spring", help="pushoff mode")
    parser.add_argument(
        "--pushoff-timing",
        choices=PUSHOFF_TIMINGS,
        default=None,
        help="with --mode impulsive: the impulse just before heel strike (pre, the default), after it with the "
        "front foot unilateral (post: flight) or pinned (post_pinned, Kuo 2002), or with it (simultaneous)",
    )


def _value_or_range(text):
    """A finite number, or ``start:stop:count`` for ``count`` evenly spaced values (argparse type).

    An axis runs upwards: ``count >= 2`` needs ``start < stop``, and ``count == 1`` (a one-point
    axis) needs ``start == stop``; anything else is taken for a typing mistake."""
    parts = text.split(":")
    if len(parts) == 1:
        return finite_float(text)
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected a number or start:stop:count, got {text!r}")
    import numpy as np

    try:
        start, stop = finite_float(parts[0]), finite_float(parts[1])
        count = positive_int(parts[2])
    except argparse.ArgumentTypeError as err:
        raise argparse.ArgumentTypeError(f"in the range {text!r} (start:stop:count): {err}") from None
    if count == 1 and start != stop:
        raise argparse.ArgumentTypeError(f"a one-point range needs start == stop, got {text!r}; or give one number")
    if count > 1 and not start < stop:
        raise argparse.ArgumentTypeError(f"a range of {count} points needs start < stop, got {text!r}")
    return np.linspace(start, stop, count)


def _param_values(args):
    values = {field: getattr(args, flag[2:].replace("-", "_")) for flag, (field, _) in PARAM_FLAGS.items()}
    return {k: v for k, v in values.items() if v is not None}


def _params(args):
    return checked_params(args.mode, _param_values(args), args.pushoff_timing)


def checked_params(mode, values, pushoff_timing=None):
    """``Params(mode=mode, pushoff_timing=..., **values)``, a value out of range reported as a CliError
    naming its flag; a pushoff timing (``None``: the default) with a mode other than impulsive is a mistake."""
    from .model.params import Params

    if pushoff_timing is not None and mode != "impulsive":
        raise CliError("--pushoff-timing", f"applies to --mode impulsive only, got --mode {mode}")
    try:
        return Params(mode=mode, pushoff_timing=pushoff_timing or "pre", **values)
    except ValueError as err:
        match = re.match(r"parameter (\w+) ", str(err))
        flags = {field: flag for flag, (field, _) in PARAM_FLAGS.items()}
        raise CliError(flags.get(match and match[1], "parameters"), str(err)) from None


def _walk(args):
    import numpy as np

    from .analysis.search import find_gait
    from .hybrid.trajectory import stride

    if args.plot:
        check_figure_path("--plot", args.plot)
    params = _params(args)
    q0 = check_q0(args.q0, params)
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
            from .plots.stride import plot_stride

            s = stride(np.array(gait.fixed_point), params)
            title = f"k={float(params.k):g} N/m, r0={float(params.r0):g} m, trig={float(params.trig):g} rad ({gait.pushoff_class})"
            save_output("--plot", args.plot, lambda name: plot_stride(s, title=title, path=name))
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


def _animate(args):
    import numpy as np

    from .analysis.search import find_gait
    from .plots.animation import WalkerAnimation, check_format, walk_strides

    target = check_output_path("--output", args.output)
    try:
        check_format(target)
    except ValueError as err:
        raise CliError("--output", str(err)) from None
    if not args.fps > 0:
        raise CliError("--fps", f"expected frames per second > 0, got {args.fps:g}")
    params = _params(args)
    q0 = check_q0(args.q0, params)
    if q0 is None:
        gait = find_gait(params, grid=args.grid)
        if gait.status != "ok":
            print(f"no gait found ({gait.search}): nothing to animate; pass --q0 to watch a walk from a state")
            return 1
        start, what = np.array(gait.orbit), f"the period-{gait.period} gait (pushoff class {gait.pushoff_class})"
    else:
        start, what = q0, f"the walk from {args.q0}"
    strides = walk_strides(start, params, args.steps)
    movie = WalkerAnimation(strides, params, fps=args.fps, dpi=args.dpi)
    n = len(movie.frames.t)
    from tqdm import tqdm

    with tqdm(total=n, desc="frames", unit="frame", disable=None, file=sys.stderr) as bar:
        save_output("--output", args.output, lambda name: movie.save(name, lambda i, _: bar.update(1)))
    width, height = movie.fig.get_size_inches() * args.dpi
    fell = "" if strides[-1].status == 0 else f"; the walker falls in step {len(strides)}"
    print(
        f"{len(strides)} steps of {what} ({movie.frames.t[-1]:.2f} s, {n} frames at {args.fps:g} fps, "
        f"{width:.0f}x{height:.0f} px){fell}: written to {args.output}"
    )
    return 0


def parse_coords(text):
    """Two different Poincare coordinates ``i,j`` in 0, 1, 2 (argparse type for ``--slice``)."""
    try:
        coords = tuple(int(x) for x in text.split(","))
    except ValueError:
        coords = ()
    if len(coords) != 2 or coords[0] == coords[1] or not set(coords) <= {0, 1, 2}:
        raise argparse.ArgumentTypeError(
            f"expected two different coordinates i,j of 0 (theta_s'), 1 (theta_n), 2 (theta_n'), got {text!r}"
        )
    return coords


def _basins(args):
    import jax
    import numpy as np

    from .analysis.basins import COORDS, DEFAULT_HALF_WIDTH, basin_slice, basins_batch
    from .analysis.search import find_gait

    if args.slice is not None and args.output is None:
        raise CliError("--slice", "needs -o FILE.png for the slice image")
    if args.output is not None:
        if args.slice is None:
            raise CliError("--output", "goes with --slice i,j (the 2-D basin image)")
        check_figure_path("--output", args.output)
    if args.n < 3 or args.n % 2 == 0:
        raise CliError("--n", f"expected an odd number >= 3 (the grid holds the gait itself), got {args.n}")
    params = _params(args)
    q0 = check_q0(args.q0, params)
    gait = find_gait(params, q0=q0, grid=args.grid)
    if gait.status != "ok":
        print(f"no gait found ({gait.search}): no basin to measure")
        return 1
    q, period = np.array(gait.fixed_point), gait.period
    batch = jax.tree_util.tree_map(lambda x: np.asarray(x)[None], params)  # one walker as a batch of one
    basin = basins_batch(q[None], [period], batch, DEFAULT_HALF_WIDTH, args.n, args.n_steps, progress=True)
    out = {
        "fixed_point": gait.fixed_point,
        "period": period,
        "coords": list(COORDS),
        "lengths": basin.lengths[0].tolist(),
        "scaled": basin.scaled[0].tolist(),
        "half_width": list(DEFAULT_HALF_WIDTH),
        "n": args.n,
        "n_steps": args.n_steps,
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(f"gait: period {period}, fixed point [{', '.join(f'{x:.8f}' for x in gait.fixed_point)}]")
        print(f"basin lengths ({args.n} perturbations over +-half width per coordinate, {args.n_steps} steps decide):")
        for name, unit, w, length, scaled in zip(
            COORDS, ("rad/s", "rad", "rad/s"), DEFAULT_HALF_WIDTH, out["lengths"], out["scaled"]
        ):
            print(f"  {name:12s} L = {length:.6g} {unit:5s} (of {2 * w:g})  scaled {scaled:.4f}")
    if args.slice is not None:
        from .plots.basins import plot_basin_slice

        codes, axes_values = basin_slice(
            q, period, params, args.slice, (args.n, args.n), DEFAULT_HALF_WIDTH, args.n_steps, progress=True
        )
        save_output("--output", args.output, lambda name: plot_basin_slice(codes, axes_values, args.slice, path=name))
        if not args.json:
            print(f"basin slice in coordinates {args.slice[0]},{args.slice[1]} written to {args.output}")
    return 0


DEFAULT_ATLAS = {"r0": "0.09:0.13:5", "trig": "-0.35:-0.15:5"}


def _atlas(args):
    import numpy as np

    from .analysis.atlas import breakdown, breakdown_line, sweep

    check_output_path("--output", args.output)
    if args.store is not None:
        check_folder("--store", args.store)
    values = _param_values(args)
    axes = {k: v for k, v in values.items() if np.ndim(v) == 1}
    if len(axes) > 2:
        flags = ", ".join(flag for flag, (field, _) in PARAM_FLAGS.items() if field in axes)
        raise CliError(flags, "an atlas sweeps one or two parameters; give the others as single numbers")
    if not axes:
        axes = {k: _value_or_range(v) for k, v in DEFAULT_ATLAS.items()}
    scalars = {k: v for k, v in values.items() if k not in axes}
    grid = np.meshgrid(*axes.values(), indexing="ij")
    checked_params(args.mode, {**scalars, **{k: g.ravel() for k, g in zip(axes, grid)}}, args.pushoff_timing)
    client, workers = None, args.workers or os.cpu_count() or 1
    if args.scheduler is not None:
        if args.workers is not None:
            raise CliError("--workers", "not with --scheduler: the cluster's workers run the chunks")
        client, workers = _dask_client(args.scheduler)
    ds = sweep(
        axes,
        scalars,
        mode=args.mode,
        pushoff_timing=args.pushoff_timing or "pre",
        workers=workers,
        store=args.store,
        n_iter=args.iter,
        chunk_size=args.chunk,
        log=lambda line: print(line, file=sys.stderr),
        search=not args.no_search,
        executor=None if client is None else client.get_executor(),
    )
    if client is not None:
        client.close()
    kept = "" if args.store is None else f"; the chunks are kept in --store {args.store}: a rerun resumes from them"
    save_output("--output", args.output, ds.to_netcdf, note=kept)
    print(f"{breakdown_line(breakdown(ds))}; written to {args.output}")
    return 0


def _dask_client(address):
    """A ``dask.distributed`` client of the scheduler at ``address`` and how many chunks its
    workers run at once (their threads), or CliError: no Dask, no scheduler there, no workers."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise CliError("--scheduler", "needs Dask: pip install 'dask[distributed]'") from None
    try:
        client = Client(address, timeout=10)
    except (OSError, ValueError, TypeError) as err:
        raise CliError("--scheduler", f"no Dask scheduler reached at {address} ({err})") from None
    threads = sum(w["nthreads"] for w in client.scheduler_info()["workers"].values())
    if not threads:
        client.close()
        raise CliError(
            "--scheduler", f"the scheduler at {address} has no workers; start them with: dask worker {address}"
        )
    return client, threads


def _plot(args):
    from .paper.samples import fig3_samples, paper_points
    from .plots.atlas import plot_atlas, plot_metric

    ds = load_atlas("atlas", args.atlas)
    check_figure_path("--output", args.output)
    curves = () if args.boundaries is None else load_curves("--boundaries", args.boundaries)
    if args.metric is None:
        samples = () if args.no_insets else fig3_samples(ds)
        save_output("--output", args.output, lambda name: plot_atlas(ds, samples=samples, path=name, boundaries=curves))
    else:
        points = paper_points(ds) if ds["status"].dims == ("r0", "trig") else {}
        save_output("--output", args.output, lambda name: plot_metric(ds, args.metric, points, path=name))
        for name, (r0, trig, speed, mcot) in points.items():
            print(f"{name}: r0 {r0:g} m, trig {trig:g} rad: speed {speed:.4f} m/s, mCoT {mcot:.4f}")
    print(f"figure written to {args.output}")
    return 0


def load_curves(flag, path):
    """The bifurcation curves in ``path``, the JSON that ``tcaacg continue --two-param ... --json``
    prints, or CliError naming what is wrong."""
    source = check_input_file(flag, path)
    try:
        curves = json.loads(source.read_text())["two_parameter"]["curves"]
        for c in curves:
            c["type"], c["fields"], [pt["values"] for pt in c["points"]]
    except (ValueError, KeyError, TypeError):
        raise CliError(flag, f"{path} is not the JSON of tcaacg continue --two-param ... --json") from None
    return curves


# The atlases of the impulsive pushoff's other timings in make_figures (paper.figures.MODELS).
FIGURE_TIMINGS = ("impulsive_post", "impulsive_post_pinned", "impulsive_simultaneous")


def _figures(args):
    from .paper.figures import make_figures

    check_folder("--out", args.out)
    names = ("k100", "k300", "impulsive", "basins_k100", *FIGURE_TIMINGS)
    given = {name: getattr(args, f"atlas_{name}") for name in names}
    for name, path in given.items():
        if path:
            load_atlas(f"--atlas-{name.replace('_', '-')}", path)
    numbers = make_figures(
        args.out,
        args.resolution,
        {k: v for k, v in given.items() if v},
        workers=args.workers,
        log=lambda line: print(line, file=sys.stderr),
        search=not args.no_search,
    )
    print(json.dumps(numbers, indent=2))
    return 0


def _parse_bounds(text, fields):
    """``--bounds NAME=LO:HI[,NAME=LO:HI...]`` as ``{name: (lo, hi)}``: known fields, finite, lo < hi."""
    bounds = {}
    for item in filter(None, text.split(",")):
        name, _, values = item.partition("=")
        lo, _, hi = values.partition(":")
        try:
            low, high = finite_float(lo), finite_float(hi)
        except argparse.ArgumentTypeError:
            raise CliError("--bounds", f"expected NAME=LO:HI[,...] with finite numbers, got {item!r}") from None
        if name.strip() not in fields:
            raise CliError("--bounds", f"{name.strip()!r} is not one of {', '.join(fields)}")
        if not low < high:
            raise CliError("--bounds", f"expected LO < HI, got {item!r}")
        bounds[name.strip()] = (low, high)
    return bounds


def _optimise(args):
    import numpy as np

    from .analysis.optimisation import OptimiseSettings, OptStatus, optimise
    from .analysis.search import find_gait

    vary = tuple(v.strip() for v in args.vary.split(","))
    fields = [field for field, _ in PARAM_FLAGS.values()]
    if not all(vary) or not set(vary) <= set(fields) or len(set(vary)) != len(vary):
        raise CliError("--vary", f"expected distinct comma-separated fields of {', '.join(fields)}, got {args.vary!r}")
    if args.objective == "mcot" and args.max_mcot is not None:
        raise CliError("--max-mcot", "goes with --objective speed; with --objective mcot bound the speed: --min-speed")
    if args.objective == "speed" and args.min_speed is not None:
        raise CliError("--min-speed", "goes with --objective mcot; with --objective speed cap the cost with --max-mcot")
    if args.max_mcot is not None and not args.max_mcot > 0:
        raise CliError("--max-mcot", f"expected a cost of transport > 0, got {args.max_mcot:g}")
    if args.min_speed is not None and not args.min_speed >= 0:
        raise CliError("--min-speed", f"expected a speed >= 0, got {args.min_speed:g}")
    if not 0 <= args.margin < 1:
        raise CliError("--margin", f"expected 0 <= margin < 1 (max |eigenvalue| <= 1 - margin), got {args.margin:g}")
    bound = args.max_mcot if args.objective == "speed" else args.min_speed
    if bound is None:
        bound = np.inf if args.objective == "speed" else 0.0
    bounds = _parse_bounds(args.bounds or "", fields)
    params = _params(args)
    q0 = check_q0(args.q0, params)
    if q0 is None:
        gait = find_gait(params)
        if gait.status != "ok" or gait.period != 1:
            print(f"no stable period-1 gait at the start to optimise from ({gait.search}); pass --q0", file=sys.stderr)
            return 1
        q0 = np.array(gait.fixed_point)
    result = optimise(
        params,
        q0,
        args.objective,
        bound,
        vary,
        margin=args.margin,
        bounds=bounds,
        settings=OptimiseSettings(max_evals=args.max_evals),
    )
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


def _continue(args):
    from .analysis.continuation import continue_branch

    fields = [field for field, _ in PARAM_FLAGS.values()]
    if args.along not in fields:
        raise CliError("--along", f"expected one of {', '.join(fields)}, got {args.along!r}")
    if args.start == args.stop:
        raise CliError("--to", f"the range must have two different ends, got --from {args.start:g} --to {args.stop:g}")
    if args.plot:
        check_figure_path("--plot", args.plot)
    values = _param_values(args)
    params = checked_params(args.mode, {**values, args.along: args.start}, args.pushoff_timing)
    try:
        checked_params(args.mode, {**values, args.along: args.stop}, args.pushoff_timing)
    except CliError as err:
        raise CliError("--to", str(err)) from None
    q0 = check_q0(args.q0, params)
    if args.two_param is not None:
        if args.two_param not in fields or args.two_param == args.along:
            raise CliError(
                "--two-param", f"expected a Params field other than --along {args.along}, got {args.two_param!r}"
            )
        if args.start2 is None or args.stop2 is None or not args.start2 < args.stop2:
            raise CliError("--from2", "--two-param needs --from2 C --to2 D with C < D")
        here = float(getattr(params, args.two_param))
        if not args.start2 <= here <= args.stop2:
            raise CliError(
                "--from2", f"the range {args.start2:g}..{args.stop2:g} must hold {args.two_param} = {here:g}"
            )
        checked_params(args.mode, {**values, args.along: args.start, args.two_param: args.start2}, args.pushoff_timing)
        checked_params(args.mode, {**values, args.along: args.start, args.two_param: args.stop2}, args.pushoff_timing)
    result = continue_branch(params, args.along, args.stop, q0=q0, period=args.period, switch=not args.no_switch)
    two = None
    if args.two_param is not None:
        from .analysis.curves import continue_two_param

        two = continue_two_param(params, result, args.two_param, args.start2, args.stop2)
    if args.json:
        out = result.as_dict()
        if two is not None:
            out["two_parameter"] = two.as_dict()
        print(json.dumps(out))
    else:
        for i, b in enumerate(result.branches):
            head = f"branch {i}: period {b.period}, {len(b.points)} points"
            if b.points:
                head += f", {args.along} {b.points[0].value:.6g} .. {b.points[-1].value:.6g}"
            print(
                head
                + f"; ends: {b.end['reason']} at {b.end.get('value', float('nan')):.10g} ({b.end.get('detail', '')})"
            )
            for e in b.events:
                print(f"  {e.type:16s} {args.along} = {e.value:.10f}  {e.detail}")
        for line in two.summary() if two is not None else ():
            print(line)
    if args.plot:
        from .plots.bifurcation import plot_bifurcation

        save_output("--plot", args.plot, lambda name: plot_bifurcation(result, path=name))
        if not args.json:
            print(f"bifurcation diagram written to {args.plot}")
    return 0 if result.branches[0].points else 1


def _add_gait_search_flags(parser, q0_help):
    """``--q0`` (its meaning, ``q0_help``, differs by command) and ``--grid`` of the gait search."""
    parser.add_argument("--q0", type=parse_state, default=None, help=q0_help)
    parser.add_argument("--grid", type=positive_int, default=7, help="coarse gait search: grid^3 starts (default 7)")


def build_parser():
    parser = _Parser(prog="tcaacg", description="The TC-AACG compass-gait walker (JAX).")
    sub = parser.add_subparsers(dest="command", required=True)
    walk = sub.add_parser("walk", help="find the walker's gait and print it")
    _add_param_flags(walk)
    _add_gait_search_flags(walk, "start state 'thetadot_s,theta_n,thetadot_n' (default: a typical one)")
    walk.add_argument("--steps", type=positive_int, default=150, help="steps to walk before deciding (default 150)")
    walk.add_argument("--json", action="store_true", help="print one JSON object")
    walk.add_argument("--plot", default=None, metavar="FILE.png", help="save the stride plot")
    walk.set_defaults(run=_walk)

    anim = sub.add_parser(
        "animate", help="animate the walker's gait (or a walk from --q0) over some steps, to a GIF or MP4 file"
    )
    _add_param_flags(anim)
    _add_gait_search_flags(
        anim, "animate the walk from this liftoff state 'thetadot_s,theta_n,thetadot_n' (default: the gait walk finds)"
    )
    anim.add_argument("--steps", type=positive_int, default=4, help="steps to show (default 4)")
    anim.add_argument(
        "--fps", type=finite_float, default=25.0, help="frames per second of the gait's time: real time (default 25)"
    )
    anim.add_argument(
        "--dpi", type=positive_int, default=72, help="pixels per inch of the 8 x 3 inch frame (default 72)"
    )
    anim.add_argument(
        "-o", "--output", default="walk.gif", help="FILE.gif (Pillow) or FILE.mp4 (needs ffmpeg) (default walk.gif)"
    )
    anim.set_defaults(run=_animate)

    basins = sub.add_parser(
        "basins", help="the basins of attraction of the walker's gait (paper Fig. 5): three lengths, a 2-D slice"
    )
    _add_param_flags(basins)
    _add_gait_search_flags(
        basins, "start state 'thetadot_s,theta_n,thetadot_n' of the gait search (default: as in walk)"
    )
    basins.add_argument(
        "--n", type=positive_int, default=25, help="perturbations per coordinate, odd (default 25; n x n in a slice)"
    )
    basins.add_argument(
        "--n-steps", type=positive_int, default=200, help="steps a perturbed walk has to return (default 200)"
    )
    basins.add_argument(
        "--slice", type=parse_coords, default=None, metavar="I,J", help="also the 2-D slice in coordinates I,J"
    )
    basins.add_argument("-o", "--output", default=None, metavar="FILE.png", help="the slice image (with --slice)")
    basins.add_argument("--json", action="store_true", help="print one JSON object")
    basins.set_defaults(run=_basins)

    sweep = sub.add_parser("atlas", help="gaits over a grid of one or two parameters (paper Fig. 3) to a netCDF file")
    _add_param_flags(sweep, ranges=True)
    sweep.add_argument("-o", "--output", default="atlas.nc", help="netCDF file to write (default atlas.nc)")
    sweep.add_argument(
        "--workers",
        type=positive_int,
        default=None,
        help="worker processes (default: one per core; 1 = in this process)",
    )
    sweep.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the chunks on the workers of this Dask distributed scheduler (e.g. tcp://host:8786) instead",
    )
    sweep.add_argument("--chunk", type=positive_int, default=128, help="points per vmapped chunk (default 128)")
    sweep.add_argument(
        "--iter", type=positive_int, default=120, help="map iterations before deciding the period (default 120)"
    )
    sweep.add_argument(
        "--store",
        default=None,
        help="folder for finished chunks (and the result grids, memory-mapped): a rerun resumes from it",
    )
    sweep.add_argument(
        "--no-search",
        action="store_true",
        help="skip the find_gait search at the points continuation leaves without a gait (faster on grids with "
        "large regions without gaits; a gait walk finds there may then be missing; with --store, the same "
        "command without --no-search later resumes into the search)",
    )
    sweep.set_defaults(run=_atlas)

    plot = sub.add_parser(
        "plot", help="plot an atlas file (paper Fig. 3): period regions, R2/R3 boundaries, force insets"
    )
    plot.add_argument("atlas", help="netCDF file written by tcaacg atlas")
    plot.add_argument("-o", "--output", default="atlas.png", help="figure file (png or pdf)")
    plot.add_argument("--no-insets", action="store_true", help="leave out the force insets of sample gaits (a)-(d)")
    plot.add_argument(
        "--metric",
        choices=["speed", "mcot"],
        default=None,
        help="plot this metric of the stable gaits (paper Fig. 4) with p1, p2, p3",
    )
    plot.add_argument(
        "--boundaries",
        default=None,
        metavar="CURVES.json",
        help="draw the fold and period-doubling curves of 'tcaacg continue --two-param ... --json' over Fig. 3",
    )
    plot.set_defaults(run=_plot)

    figs = sub.add_parser(
        "figures", help="compute what is missing and write the paper's Figs. 3-6 (PNG and PDF) and numbers.json"
    )
    figs.add_argument(
        "--out",
        default="figs",
        help="folder for the figures and the atlases they need, with the finished chunks of an atlas "
        "being computed in OUT/atlas_store: a rerun resumes from them (default figs)",
    )
    figs.add_argument(
        "--resolution",
        choices=["small", "paper"],
        default="small",
        help="atlas grids: small (default, minutes) or paper (0.001 m x 0.01 rad, hours on 2 cores)",
    )
    for name in ("k100", "k300", "impulsive", "basins-k100", *(n.replace("_", "-") for n in FIGURE_TIMINGS)):
        figs.add_argument(f"--atlas-{name}", default=None, metavar="FILE.nc", help=f"reuse this saved {name} atlas")
    figs.add_argument(
        "--workers", type=positive_int, default=os.cpu_count() or 1, help="processes per atlas (default: one per core)"
    )
    figs.add_argument(
        "--no-search",
        action="store_true",
        help="atlases by continuation only, as 'tcaacg atlas --no-search' (much faster at the paper's "
        "resolution; kept as OUT/atlas_NAME.no-search.nc)",
    )
    figs.set_defaults(run=_figures)

    opt = sub.add_parser(
        "optimise",
        help="gradient-based design: fastest gait under an mCoT cap, or cheapest above a speed (exit 1: infeasible or no gait)",
    )
    _add_param_flags(opt)
    opt.add_argument("--objective", choices=["speed", "mcot"], required=True, help="maximise speed, or minimise mCoT")
    opt.add_argument(
        "--max-mcot", type=finite_float, default=None, help="mCoT cap for --objective speed (default: none)"
    )
    opt.add_argument(
        "--min-speed", type=finite_float, default=None, help="least speed [m/s] for --objective mcot (default: none)"
    )
    opt.add_argument("--vary", default="trig", help="comma-separated fields to optimise, e.g. trig,r0,k (default trig)")
    opt.add_argument(
        "--margin",
        type=finite_float,
        default=0.05,
        help="stability margin: max |eigenvalue| <= 1 - margin (default 0.05)",
    )
    opt.add_argument(
        "--bounds", default=None, help="box bounds NAME=LO:HI[,...] (defaults: trig=-0.6:0.3, r0=0:0.16, k=20:500)"
    )
    opt.add_argument(
        "--q0",
        type=parse_state,
        default=None,
        help="start fixed point 'thetadot_s,theta_n,thetadot_n' (default: found as in walk)",
    )
    opt.add_argument(
        "--max-evals", type=positive_int, default=300, help="budget of map-gradient evaluations (default 300)"
    )
    opt.add_argument("--json", action="store_true", help="print one JSON object")
    opt.set_defaults(run=_optimise)
    cont = sub.add_parser(
        "continue",
        help="follow a gait branch in one parameter: folds, period doublings, NS, class switches, boundaries",
    )
    _add_param_flags(cont)
    cont.add_argument(
        "--along", required=True, help="the parameter to continue in (a Params field: r0, trig, k, slope, ...)"
    )
    cont.add_argument("--from", dest="start", type=finite_float, required=True, help="start value of the parameter")
    cont.add_argument("--to", dest="stop", type=finite_float, required=True, help="end value of the parameter")
    cont.add_argument(
        "--period",
        type=int,
        choices=[1, 2, 4, 8],
        default=1,
        help="period of the branch when --q0 is given (default 1)",
    )
    cont.add_argument(
        "--q0",
        type=parse_state,
        default=None,
        help="a state near the period-P fixed point at --from (default: the gait walk finds)",
    )
    cont.add_argument("--no-switch", action="store_true", help="do not follow the period-doubled branches")
    cont.add_argument(
        "--two-param",
        default=None,
        metavar="FIELD2",
        help="also continue every fold and period doubling in (--along, FIELD2): the curves they lie on",
    )
    cont.add_argument("--from2", dest="start2", type=finite_float, default=None, help="start of FIELD2's range")
    cont.add_argument("--to2", dest="stop2", type=finite_float, default=None, help="end of FIELD2's range")
    cont.add_argument("--json", action="store_true", help="print one JSON object")
    cont.add_argument("--plot", default=None, metavar="FILE.png", help="save the bifurcation diagram")
    cont.set_defaults(run=_continue)
    return parser


def _join_negative_values(argv):
    """``--trig -0.6:0.3:91`` -> ``--trig=-0.6:0.3:91`` (parameter flags and ``--q0``): argparse
    takes a value that starts with '-' for an option unless it is a plain negative number (and
    ``-inf`` is joined too, so that the flag's check can name the mistake)."""
    out, i = [], 0
    while i < len(argv):
        token = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else ""
        negative = nxt[:1] == "-" and (nxt[1:2] in set("0123456789.") or nxt[1:4].lower() in ("inf", "nan"))
        if (token in PARAM_FLAGS or token == "--q0") and negative:
            out.append(f"{token}={nxt}")
            i += 2
        else:
            out.append(token)
            i += 1
    return out


def main(argv=None):
    """Run ``tcaacg``; returns the exit status: 0 done, 1 no gait or infeasible, 2 bad input (a flag's
    value, a path, a parameter out of range) or a result that could not be written where asked,
    each told in one line on stderr."""
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        args = build_parser().parse_args(_join_negative_values(argv))
        _configure_process()
        return args.run(args)
    except (CliError, ValueError) as err:
        print("tcaacg: error: " + " ".join(str(err).split()), file=sys.stderr)
        return 2


def command():
    """The ``tcaacg`` command: ``main``, then the process ends at once with its status. Python's
    teardown (freeing every compiled program and JAX's runtime) would add 0.6-0.8 s to each
    command and has nothing left to do: files are closed and worker pools shut down by then."""
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    command()
