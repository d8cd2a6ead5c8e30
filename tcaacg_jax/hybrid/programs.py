"""Bounding what a long-running process holds: its compiled programs.

Each compiled program of this model maps its machine code in many pieces (XLA:CPU; about 3,000
memory mappings for one Newton solve of the map, measured with ``/proc/self/maps``), and the
programs stay alive in JAX's caches. A process that passes the kernel's ``vm.max_map_count``
(65,530 by default on Linux) aborts with no message: a research script, or a test process,
running many atlases, basins and optimisations compiles dozens of distinct programs. So the
long loops (each atlas chunk) call ``release_if_crowded``, which drops every compiled program
(``jax.clear_caches``) once the process holds a third of that limit; what is needed again is
then reloaded from the persistent compilation cache (``TCAACG_CACHE``) or recompiled. Resident
memory is no such bound: it hardly falls when programs are dropped (the allocator keeps it).
"""

import functools
import hashlib
import os
import re
from pathlib import Path

from .files import remove_older, remove_stale_temporaries, write_atomically

UNUSED_AFTER = 30 * 86400.0  # [s]: a saved program not loaded for this long is deleted (see ``saved``)

_MAX_MAP_COUNT = Path("/proc/sys/vm/max_map_count")


def memory_mappings() -> int | None:
    """The number of memory mappings of this process (None where /proc is not available)."""
    try:
        with open("/proc/self/maps") as maps:
            return sum(1 for _ in maps)
    except OSError:
        return None


def rss_bytes() -> int | None:
    """This process's resident memory [bytes] (None where /proc is not available)."""
    try:
        with open("/proc/self/statm") as statm:
            return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        return None


def mapping_limit() -> int | None:
    """The kernel's limit on memory mappings per process (None where unknown)."""
    try:
        return int(_MAX_MAP_COUNT.read_text())
    except (OSError, ValueError):
        return None


def release_if_crowded(fraction: float = 1 / 3) -> bool:
    """Drop every compiled program (``jax.clear_caches``) when this process holds more than
    ``fraction`` of ``vm.max_map_count`` memory mappings; returns whether it did. Costs a read of
    ``/proc/self/maps`` (milliseconds)."""
    import jax

    mappings, limit = memory_mappings(), mapping_limit()
    crowded = mappings is not None and limit is not None and mappings > fraction * limit
    if crowded:
        _SAVED.clear()
        jax.clear_caches()
    return crowded


# ----- how XLA compiles them ----------------------------------------------------------------
# XLA:CPU's fusion emitters, its default code generator in jaxlib 0.10, take twice as long to
# compile this model's programs as its elemental emitters, and the code they make runs no faster
# (``benchmarks/bench_compile.py``, one core: the step with its Jacobian for 16 walkers, 50.7 s
# against 25.6 s to compile, 8.8 against 7.3 ms to run). So importing the package asks XLA for the elemental
# emitters through ``XLA_FLAGS``, which XLA reads once, when JAX first computes anything: a process
# that computed with JAX before it imported this package keeps XLA's default. Only for the jaxlib
# versions measured: XLA aborts the process on a flag it does not know.

ELEMENTAL_EMITTERS = "--xla_cpu_use_fusion_emitters=false"
MEASURED_JAXLIB = ((0, 10),)  # jaxlib (major, minor) versions that know the flag and were measured


def prefer_elemental_emitters() -> bool:
    """Put ``ELEMENTAL_EMITTERS`` first in ``XLA_FLAGS``, unless ``XLA_FLAGS`` sets that option
    already (the user's choice stands) or this jaxlib was not measured; returns whether it did."""
    from importlib.metadata import version

    flags = os.environ.get("XLA_FLAGS", "")
    name = ELEMENTAL_EMITTERS.split("=")[0]
    measured = tuple(int(x) for x in version("jaxlib").split(".")[:2]) in MEASURED_JAXLIB
    if name in flags or not measured:
        return False
    # First: XLA stops reading at a word without "--" (the common "intra_op_parallelism_threads=1").
    os.environ["XLA_FLAGS"] = f"{ELEMENTAL_EMITTERS} {flags}".strip()
    return True


# ----- programs kept on disk, so that a new process does not trace them again ----------------
# JAX's persistent compilation cache keeps compiled code, but finds it by the lowered program, so
# every process still traces and lowers each program first: 8 s for one Newton solve of the map,
# 17-60 s for an attractor, most of a short command's time. ``saved`` keeps the lowered program
# itself (``jax.export``, StableHLO) beside that cache, so a later process loads it in
# milliseconds, and its compiled code for this machine (``jax.experimental.serialize_executable``),
# so that the process need not lower the loaded program into a call and look that up in the
# compilation cache either: for the Newton solve of ``tcaacg walk``, 0.48 s to lower and 1.59 s
# to read from that cache, against 1.18-1.35 s to load its code (one core).

_SAVED: dict = {}  # key -> (compiled or jitted call of the saved program, output description); None: not exportable
_STATIC_TYPES = (bool, int, float, str, type(None))


@functools.cache
def source_hash() -> str:
    """A hash of the package's source: a program saved by other code is never used."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).resolve().parents[1].rglob("*.py")):
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _folder() -> Path | None:
    """Where saved programs live: ``exported/`` in JAX's persistent compilation cache, if one is
    configured and ``TCAACG_SAVED_PROGRAMS`` is not ``0``."""
    import jax

    cache = jax.config.jax_compilation_cache_dir
    if not cache or os.environ.get("TCAACG_SAVED_PROGRAMS", "1") == "0":
        return None
    return Path(cache) / "exported"


def _describe(out, leaves: list):
    """A picklable description of the pytree ``out`` (its arrays appended to ``leaves``), or
    TypeError for a node it cannot rebuild."""
    import dataclasses

    import equinox as eqx
    import jax

    if isinstance(out, (jax.Array, jax.core.Tracer)):
        leaves.append(out)
        return None
    if isinstance(out, eqx.Module):
        fields = [(f.name, _describe(getattr(out, f.name), leaves)) for f in dataclasses.fields(out)]
        return ("object", type(out).__module__, type(out).__qualname__, fields)
    if isinstance(out, tuple) and hasattr(out, "_fields"):
        fields = [(name, _describe(value, leaves)) for name, value in zip(out._fields, out)]
        return ("object", type(out).__module__, type(out).__qualname__, fields)
    if isinstance(out, (tuple, list)):
        return (type(out).__name__, [_describe(x, leaves) for x in out])
    if isinstance(out, _STATIC_TYPES):
        return ("constant", out)
    raise TypeError(f"cannot save a program returning {type(out).__name__}")


def _rebuild(description, leaves):
    """The pytree of ``description`` with the arrays of the iterator ``leaves``."""
    import importlib

    if description is None:
        return next(leaves)
    kind = description[0]
    if kind == "constant":
        return description[1]
    if kind in ("tuple", "list"):
        items = [_rebuild(d, leaves) for d in description[1]]
        return tuple(items) if kind == "tuple" else items
    _, module, qualname, fields = description
    cls = importlib.import_module(module)
    for name in qualname.split("."):
        cls = getattr(cls, name)
    values = {name: _rebuild(d, leaves) for name, d in fields}
    if issubclass(cls, tuple):
        return cls(**values)
    obj = object.__new__(cls)
    for name, value in values.items():
        object.__setattr__(obj, name, value)
    return obj


def _key(fn, leaves, static) -> str | None:
    """The name of ``fn``'s saved program for these inputs, or None if a static input has no
    stable text (a function, say)."""
    import jax

    constants = jax.tree_util.tree_leaves(static)
    if not all(isinstance(c, _STATIC_TYPES) for c in constants):
        return None
    text = repr(
        (
            fn.__module__,
            fn.__qualname__,
            str(jax.tree_util.tree_structure(static)),
            constants,
            [(tuple(x.shape), str(x.dtype)) for x in leaves],
            jax.__version__,
            jax.default_backend(),
            bool(jax.config.jax_enable_x64),
            source_hash(),
        )
    )
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _export(fn, dynamic_tree, static, leaves, path: Path):
    """Export ``fn`` for inputs like ``leaves`` and save it to ``path`` (atomically);
    returns what ``_load`` does."""
    import pickle

    import equinox as eqx
    import jax

    described = {}

    def flat(*leaves):
        args, kwargs = eqx.combine(jax.tree_util.tree_unflatten(dynamic_tree, leaves), static)
        out_leaves = []
        described["out"] = _describe(fn(*args, **kwargs), out_leaves)
        return out_leaves

    avals = [jax.ShapeDtypeStruct(x.shape, x.dtype) for x in leaves]
    exported = jax.export.export(jax.jit(flat))(*avals)
    # Source locations left out: a program that only moved in its files is the same code.
    text = "\n".join(line for line in exported.mlir_module().splitlines() if not line.startswith("#loc"))
    content = hashlib.sha256(re.sub(r" loc\(#loc\d*\)", "", text).encode()).hexdigest()[:32]
    blob = pickle.dumps((exported.serialize(), described["out"], content))
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomically(path, lambda name: Path(name).write_bytes(blob))
    return exported, described["out"], content


def _load(path: Path):
    """``(exported program, output description, hash of its code)`` from a ``.program`` file."""
    import pickle

    import jax

    blob, description, content = pickle.loads(path.read_bytes())
    os.utime(path)  # its modification time says when it was last used (``_tidy``)
    return jax.export.deserialize(bytearray(blob)), description, content


# A debug option at its default value (dumps need xla_dump_to anyway): see ``_compile_afresh``.
_COMPILE_OPTIONS = {"xla_enable_dumping": False}


@functools.cache
def _machine() -> str:
    """A hash of what compiled code depends on beyond its program: jaxlib, the device, XLA's
    flags, ``_COMPILE_OPTIONS`` and the host's CPU (its model and instruction-set flags, where
    /proc says)."""
    import platform

    import jax
    import jaxlib

    device = jax.devices()[0]
    try:
        with open("/proc/cpuinfo") as info:
            cpu = [line for line in info if line.startswith(("model name", "flags"))][:2]
    except OSError:
        cpu = [platform.processor()]
    flags = os.environ.get("XLA_FLAGS", "")
    platform_version = device.client.platform_version
    text = repr(
        (jaxlib.__version__, device.platform, device.device_kind, platform_version, flags, _COMPILE_OPTIONS, cpu)
    )
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _compile_afresh(call, leaves):
    """``call`` compiled by XLA for inputs like ``leaves``, not loaded from JAX's compilation
    cache: an executable that cache loaded cannot be serialised again (jaxlib 0.10: its copy
    fails with "Function ... not found"). ``_COMPILE_OPTIONS`` give this compile a cache key of
    its own, and the cache is not written: the executable file keeps the code. (The code in one
    piece, without XLA's parallel codegen split, loaded in 0.7x the time, but the step with its
    Jacobian ran 1.2x slower in ``benchmarks/bench_compile.py`` and the paper-grid atlas took
    177-181 s against 173-174 s, two runs each.)"""
    import jax

    lowered = call.lower(*[jax.ShapeDtypeStruct(x.shape, x.dtype) for x in leaves])
    name = "jax_persistent_cache_min_compile_time_secs"
    previous = getattr(jax.config, name)
    jax.config.update(name, float("inf"))
    try:
        return lowered.compile(dict(_COMPILE_OPTIONS))
    finally:
        jax.config.update(name, previous)


def _compiled(folder: Path, name: str, key: str, fn, dynamic_tree, static, leaves):
    """``(call, output description)`` of ``fn``'s program for inputs like ``leaves``, or None
    where ``fn`` cannot be exported. The program comes from ``NAME-KEY.program`` (exported and
    saved when that is absent, damaged or from another version), its code for this machine from
    ``NAME-CODE-MACHINE.executable`` (compiled and saved when absent): a new process then
    neither traces, lowers nor compiles it, and a program that only changed its key (any edit
    of the package does) keeps its code."""
    import pickle
    import zlib

    import jax
    from jax.experimental import serialize_executable

    program = folder / f"{name}-{key}.program"
    try:
        exported, description, content = _load(program)
    except Exception:  # absent, damaged or from another version: export it (again)
        try:
            exported, description, content = _export(fn, dynamic_tree, static, leaves, program)
        except Exception:
            return None
    call = jax.jit(exported.call)
    try:
        # What lowering the exported program would do first: set up the LAPACK kernels its
        # custom calls (jnp.linalg) run on a CPU; code loaded without it calls them unset.
        from jax._src.lax.linalg import initialize_lapack
    except ImportError:  # a private function: where it is gone, JAX's compilation cache serves
        return call, description
    initialize_lapack()
    executable = folder / f"{name}-{content}-{_machine()}.executable"
    try:
        payload, in_tree, out_tree = pickle.loads(zlib.decompress(executable.read_bytes()))
        os.utime(executable)
        return serialize_executable.deserialize_and_load(payload, in_tree, out_tree), description
    except Exception:  # absent, damaged, or for another jaxlib
        pass
    try:
        compiled = _compile_afresh(call, leaves)
        blob = zlib.compress(pickle.dumps(serialize_executable.serialize(compiled)), 1)
    except Exception:  # code that cannot be serialised: the jitted call compiles it as it goes
        return call, description
    try:
        write_atomically(executable, lambda name: Path(name).write_bytes(blob))
    except OSError:
        pass
    return compiled, description


_TIDIED: set = set()  # the folders ``_tidy`` has seen in this process


def _tidy(folder: Path) -> None:
    """Once per process and folder: delete the temporaries of killed writers and the saved
    programs not used for ``UNUSED_AFTER`` (every change of the package's source or of JAX
    keys new ones, so the old would otherwise pile up)."""
    if folder in _TIDIED or not folder.is_dir():
        return
    _TIDIED.add(folder)
    remove_stale_temporaries(folder)
    for pattern in ("*.program", "*.executable"):
        remove_older(folder, pattern, UNUSED_AFTER)


def _avals(leaves) -> tuple:
    return tuple((x.shape, x.dtype) for x in leaves)


def saved(fn):
    """``fn`` (a jitted function) whose lowered program (``jax.export``) and compiled code for this
    machine are kept on disk, per distinct static inputs and input shapes, next to JAX's
    persistent compilation cache (``_compiled``).

    Only where that cache is configured (the command line and the test suite configure it) and
    only for concrete calls: called inside ``jit``, ``vmap`` or a derivative, ``fn`` runs as
    itself. A program that cannot be exported (one with host callbacks, as Equinox's runtime
    checks are unless ``EQX_ON_ERROR=nan``) or saved also runs as itself. The key covers the
    function, every static input, the input shapes and dtypes, the versions of JAX and of this
    package's source (a hash of its files), the backend and the precision; the compiled code's
    name is its program's code and ``_machine()``. Files not loaded for ``UNUSED_AFTER`` (30
    days) are deleted, with the temporaries of killed writers, when a process first uses the
    folder."""
    import inspect

    signature = inspect.signature(fn)
    _keys = {}  # (input structure, statics, shapes) -> key: hashing their text costs ~1 ms a call

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        import equinox as eqx
        import jax

        folder = _folder()
        if folder is None:
            return fn(*args, **kwargs)
        _tidy(folder)
        bound = signature.bind(*args, **kwargs)
        bound.apply_defaults()
        dynamic, static = eqx.partition((bound.args, bound.kwargs), eqx.is_array)
        leaves, dynamic_tree = jax.tree_util.tree_flatten(dynamic)
        if any(isinstance(x, jax.core.Tracer) for x in leaves):
            return fn(*args, **kwargs)
        constants, static_tree = jax.tree_util.tree_flatten(static)
        try:
            key = _keys[memo := (dynamic_tree, static_tree, tuple((type(c), c) for c in constants), _avals(leaves))]
        except KeyError:
            key = _keys[memo] = _key(fn, leaves, static)
        except TypeError:  # an unhashable static input
            key = _key(fn, leaves, static)
        if key is None:
            return fn(*args, **kwargs)
        if key not in _SAVED:
            _SAVED[key] = _compiled(folder, fn.__qualname__.replace(".", "_"), key, fn, dynamic_tree, static, leaves)
        if _SAVED[key] is None:
            return fn(*args, **kwargs)
        call, description = _SAVED[key]  # numpy leaves as they are: converting each costs ~45 us
        return _rebuild(description, iter(call(*leaves)))

    return wrapper
