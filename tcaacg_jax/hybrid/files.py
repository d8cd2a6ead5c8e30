"""Files that are either whole or absent: written beside their target and renamed onto it.

A process killed while writing leaves at most a temporary file (``.NAME.*.tmp.SUFFIX``, never
read as data); the target is absent, its previous complete version or the new complete one.
Used for the atlas's chunk store, the saved programs of ``programs.py``, the datasets of
``tcaacg figures`` and every output of the command line."""

import os
import tempfile
import time
from pathlib import Path

STALE_AFTER = 600.0  # [s]: a file is written in seconds at most; older temporaries are a killed writer's
TEMPORARIES = ".*.tmp*"  # the glob of this module's temporary files


def write_atomically(path, write) -> None:
    """Call ``write(name)`` to write a file that becomes ``path`` only once complete.

    ``name`` is a new file beside ``path``, uniquely named (concurrent writers of one target do
    not share it) and ending in ``path``'s suffix (writers that go by it, as numpy's and
    matplotlib's do, see the same one); on the same file system, so the rename is atomic. It is
    fsynced before ``os.replace`` puts it in place, and the folder after, so a crash does not
    lose the rename; it gets the mode a new file would (the umask's). On any error the
    temporary file is removed and the error raised."""
    path = Path(path)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp" + path.suffix)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    try:
        write(name)
        with open(name, "rb+") as f:
            os.fsync(f.fileno())
        os.chmod(name, 0o666 & ~umask)  # mkstemp makes it private
        os.replace(name, path)
    except BaseException:
        Path(name).unlink(missing_ok=True)
        raise
    _fsync_folder(path.parent)


def remove_stale_temporaries(folder, older_than: float = STALE_AFTER) -> int:
    """Delete the temporary files of ``write_atomically`` in ``folder`` last modified more than
    ``older_than`` seconds ago (left by a writer killed before its rename); returns how many.
    Younger ones may belong to a live writer sharing the folder, and stay."""
    return remove_older(folder, TEMPORARIES, older_than)


def remove_older(folder, pattern: str, older_than: float) -> int:
    """Delete the files of ``folder`` matching the glob ``pattern`` last modified more than
    ``older_than`` seconds ago; returns how many."""
    now, removed = time.time(), 0
    for path in Path(folder).glob(pattern):
        try:
            if now - path.stat().st_mtime > older_than:
                path.unlink()
                removed += 1
        except OSError:  # renamed or removed by another process meanwhile, or (Windows) still open
            pass
    return removed


def _fsync_folder(folder: Path) -> None:
    """Make a rename in ``folder`` durable (a no-op where folders cannot be opened, e.g. Windows)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
