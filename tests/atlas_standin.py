"""A stand-in for ``atlas.solve_chunk`` that answers a chunk at once by a rule, so that the atlas's
host side (waves, chunks, the store, the result grids) can be run at 10^4-10^6 points in
seconds: ``tests/test_atlas_host.py`` and ``benchmarks/bench_atlas_host.py``. It is not a
model of the walker: the real chunks are tested everywhere else.

The rule: a point walks inside an ellipse of the (r0, trig) plane, with a band across it
without gaits (``band=True``: a bridging wave then reaches the far side); a tracked orbit
arrives or not depending on its source, its start state and the target, so that which
neighbour a point is continued from, and from what state, shows in its outputs; the search
finds gaits at some points near r0 = 0."""

from concurrent.futures import Executor, Future

import numpy as np

from tcaacg_jax.analysis.atlas import OUTPUTS
from tcaacg_jax.model.status import Status


def _hash(*arrays):
    return np.abs(sum(np.round(a * 1e6).astype(np.int64) * (7919 * (i + 1)) for i, a in enumerate(arrays)))


class StandIn(Executor):
    """Runs ``solve_chunk``'s tasks by the rule of the module docstring (``fn`` is not called)."""

    def __init__(self, band: bool = True):
        self.band = band

    def submit(self, fn, kind, qs, periods, sources, fields, mode, n_iter, pushoff_timing="pre"):
        m = len(fields["r0"])
        x, y = (fields["r0"] - 0.08) / 0.08, (fields["trig"] + 0.25) / 0.1
        walks = (x**2 + y**2 < 0.8) & ~(self.band & (np.abs(x) < 0.1))
        out = {name: np.zeros((m,) + ((3,) if name == "q" else ())) for name in OUTPUTS}
        if kind == "track":
            ok = walks & (_hash(sources["r0"], sources["trig"], qs[:, 0], fields["trig"]) % 7 != 0)
            out["q"] = qs * 0.5 + np.stack([sources["r0"], sources["trig"], fields["r0"]], 1)
            out["period"] = np.where(_hash(fields["r0"]) % 11 == 0, 2 * periods, periods)
            out["start"] = qs + 1
        elif kind == "settle":
            ok = walks & (_hash(qs[:, 1], fields["r0"]) % 5 != 0)
            out["q"], out["period"] = qs + 0.25, np.ones(m)
        else:
            ok = (fields["r0"] < 0.03) & (_hash(fields["trig"]) % 3 == 0)
            out["q"], out["period"], out["found"] = np.stack([fields["r0"]] * 3, 1), np.full(m, 4), ok
        out["status"] = np.where(ok, Status.OK, Status.FALL_BACK + _hash(fields["trig"]) % 4).astype(np.int64)
        out["period"] = out["period"].astype(np.int64)
        out["pushoff_class"] = (_hash(fields["r0"]) % 3).astype(np.int64)
        out["speed"] = fields["r0"] + out["q"][:, 0]
        future = Future()
        future.set_result(out)
        return future
