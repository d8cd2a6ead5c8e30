"""``tcaacg atlas`` that SIGKILLs its own process at a chosen moment (``tests/test_store_kill.py``).

    python killed_atlas.py MOMENT N [tcaacg atlas flags...]

MOMENT is ``compute`` (as the N-th chunk starts computing: nothing of it is written), ``saved``
(right after the N-th chunk file is in place) or ``write`` (halfway through writing the N-th
chunk's temporary file, before its rename), counted over the chunks this process computes; or
``none``, to run to the end. SIGKILL, as the kernel's OOM killer or a scheduler's time limit
would: no handler, no cleanup, no flush.
"""

import os
import signal
import sys

import numpy as np

import tcaacg_jax.analysis.atlas as atlas_module
import tcaacg_jax.analysis.store as store_module
from tcaacg_jax.cli import main


def die():
    os.kill(os.getpid(), signal.SIGKILL)


def arm(moment: str, n: int) -> None:
    count = {"compute": 0, "save": 0}
    solve_chunk, save_chunk, savez = atlas_module.solve_chunk, atlas_module.save_chunk, np.savez

    def counting_solve(*args):
        count["compute"] += 1
        if moment == "compute" and count["compute"] == n:
            die()
        return solve_chunk(*args)

    def counting_save(path, out):
        count["save"] += 1
        save_chunk(path, out)
        if moment == "saved" and count["save"] == n:
            die()

    def half_savez(name, **arrays):
        if moment == "write" and count["save"] == n:
            import io

            whole = io.BytesIO()
            savez(whole, **arrays)
            with open(name, "wb") as f:
                f.write(whole.getvalue()[: len(whole.getvalue()) // 2])
                f.flush()
                os.fsync(f.fileno())
            die()
        savez(name, **arrays)

    atlas_module.solve_chunk = counting_solve
    atlas_module.save_chunk = counting_save
    store_module.np.savez = half_savez


if __name__ == "__main__":
    moment, n, *argv = sys.argv[1:]
    if moment != "none":
        arm(moment, int(n))
    sys.exit(main(["atlas", *argv]))
