"""A chunk store that survives kills, corruption and concurrent writers.

A sweep (``atlas.atlas``) keeps each finished chunk of results in a folder so that a rerun
resumes where the last one stopped. Three things can go wrong with such a file, and each is
handled here:

- a process killed while writing leaves half a file: ``save_chunk`` writes to a temporary file
  with a unique name in the same folder, flushes and fsyncs it, and only then renames it onto
  the target with ``os.replace`` (atomic on POSIX and Windows; ``hybrid.files``), so the target
  is either absent, the previous complete version or the new complete version;
- a file truncated or garbled later (disk, copy, user): every file carries the sha256 of its
  arrays, and ``load_chunk`` checks it, the expected keys and the leading length, and returns
  ``None`` (saying so in one line on stderr) so that the caller recomputes the chunk rather
  than read it as data;
- two processes finishing the same chunk at once: each writes its own temporary file and the
  last rename wins; both versions are complete, so readers never see a mix.

A killed writer's temporary file is never read; ``files.remove_stale_temporaries`` (called when
a sweep opens its store) deletes those old enough that no live writer can still own them.

``store_key`` names a sweep's files by a hash of everything that changes a result: the caller's
description of the sweep (parameters, grid, seeds, iteration counts) plus the solver settings,
the package's source (so that a store outlives no change of the code, released or not) and the
versions of the numerical libraries it runs on. A chunk file can also hold what it must match
(``load_chunk``'s ``expect``: the atlas stores the grid points of each chunk), so that a file
of the right name but for other points is recomputed, not read.
"""

import functools
import hashlib
import json
import sys
import zipfile
from pathlib import Path

import numpy as np

from ..hybrid.files import write_atomically

CHECKSUM = "__sha256__"  # the entry of a chunk file that holds the checksum of the others


def checksum(out: dict) -> str:
    """The sha256 (hex) of the arrays of ``out``: names, dtypes, shapes and bytes, in name order."""
    digest = hashlib.sha256()
    for name in sorted(out):
        a = np.ascontiguousarray(out[name])
        digest.update(json.dumps([name, a.dtype.str, a.shape]).encode())
        digest.update(a.tobytes())
    return digest.hexdigest()


def save_chunk(path, out: dict) -> None:
    """Write the arrays ``out`` to ``path`` (an ``.npz`` file) atomically (``files.write_atomically``),
    with their checksum."""
    arrays = {name: np.asarray(value) for name, value in out.items()}
    if CHECKSUM in arrays:
        raise ValueError(f"{CHECKSUM!r} is reserved for the checksum of a chunk file")
    write_atomically(path, lambda name: np.savez(name, **arrays, **{CHECKSUM: np.asarray(checksum(arrays))}))


def load_chunk(path, keys, n: int, expect: dict | None = None) -> dict | None:
    """The arrays of the chunk file ``path`` if it is complete and what the caller expects, else None.

    ``keys``: the names the file must hold (no more, no fewer); ``n``: the leading length of
    every array (the chunk's number of points); ``expect``: arrays (named among ``keys``) the
    file's must equal, e.g. the chunk's grid points. A missing file gives None silently; a file
    that cannot be read (truncated, garbled, not an npz), whose checksum does not match, or whose
    keys, lengths or expected arrays differ gives None and one line on stderr, so that the caller
    recomputes the chunk (``save_chunk`` then replaces the bad file)."""
    path = Path(path)
    if not path.exists():
        return None
    arrays, problem = _read(path, keys, n, expect or {})
    if problem is not None:
        print(f"store: chunk {path} {problem}; recomputing it", file=sys.stderr)
        return None
    return arrays


def _read(path: Path, keys, n: int, expect: dict) -> tuple[dict, str | None]:
    """The arrays of a chunk file and what is wrong with it (None if nothing)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as err:
        return {}, f"is unreadable ({type(err).__name__}: {err})"
    stored = arrays.pop(CHECKSUM, None)
    if stored is None or stored.shape != () or str(stored) != checksum(arrays):
        return arrays, "fails its checksum"
    if set(arrays) != set(keys):
        return arrays, f"holds {sorted(arrays)}, expected {sorted(keys)}"
    lengths = {name: a.shape[0] if a.ndim else None for name, a in arrays.items()}
    if any(length != n for length in lengths.values()):
        return arrays, f"has leading lengths {lengths}, expected {n}"
    for name, value in expect.items():
        if not np.array_equal(arrays[name], value):
            return arrays, f"holds other {name} than this chunk's"
    return arrays, None


def solver_settings(config) -> dict:
    """The fields of a ``SolverConfig`` as JSON-able values (the solver by its class name)."""
    import dataclasses

    return {f.name: _plain(getattr(config, f.name)) for f in dataclasses.fields(config)}


def _plain(value):
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    return type(value).__qualname__


@functools.cache
def _versions() -> dict:
    """The versions of the libraries a result depends on (read once: a megabyte of metadata parsing)."""
    from importlib.metadata import version

    return {lib: version(lib) for lib in ("tcaacg_jax", "jax", "diffrax", "equinox")}


def store_key(spec: dict, config=None) -> str:
    """A short hash (12 hex digits) naming a sweep's chunk files, so one store holds several sweeps.

    ``spec``: a JSON-able description of the sweep (parameters, grid, seeds, iterations, chunking);
    to it are added the solver settings ``config`` (default: the map's ``DEFAULT_CONFIG``), a
    hash of the package's source and the versions of tcaacg_jax, jax, diffrax and equinox, so
    that a store written with other settings or code is never read as this sweep's results."""
    from ..hybrid.poincare import DEFAULT_CONFIG
    from ..hybrid.programs import source_hash

    full = {
        **spec,
        "solver_settings": solver_settings(DEFAULT_CONFIG if config is None else config),
        "source": source_hash(),
        "versions": _versions(),
    }
    return hashlib.sha1(json.dumps(full, sort_keys=True).encode()).hexdigest()[:12]
