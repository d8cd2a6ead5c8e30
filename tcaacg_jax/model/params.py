"""The walker's parameters as an immutable, batchable pytree.

Units are SI (kg, m, s, rad, N/m, J). Every numeric field is a float64 array; all fields
share one batch shape (``Params.shape``), so a ``Params`` of shape ``(n,)`` can be passed
straight to ``jax.vmap(..., in_axes=(0, 0))`` together with a batch of states.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

MODES = ("spring", "impulsive", "passive")
# When the impulsive pushoff acts against the collision (docs/model.md, "Impulsive pushoff timing").
PUSHOFF_TIMINGS = ("pre", "post", "post_pinned", "simultaneous")

# name -> (default, lower, upper, lower_open, upper_open, description of the valid range)
_FIELDS = {
    "m_b": (1.0, 0.0, math.inf, True, True, "m_b > 0 (kg)"),
    "l": (1.0, 0.0, math.inf, True, True, "l > 0 (m)"),
    "g": (9.81, 0.0, math.inf, True, True, "g > 0 (m/s^2)"),
    "b": (0.5, 0.0, None, True, False, "0 < b <= l (m)"),
    "k": (100.0, 0.0, math.inf, True, True, "k > 0 (N/m)"),
    "r0": (0.11, 0.0, None, False, True, "0 <= r0 < l (m)"),
    "trig": (-0.25, -math.pi / 2, math.pi / 2, False, False, "-pi/2 <= trig <= pi/2 (rad)"),
    "slope": (0.0, -0.5, 0.5, False, False, "-0.5 <= slope <= 0.5 (rad)"),
    "energy": (0.0, 0.0, math.inf, False, True, "energy >= 0 (J)"),
}
PARAMETER_FIELDS = tuple(_FIELDS)  # the numeric fields, in order


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def namespace(*arrays):
    """``numpy`` when every one of ``arrays`` is a numpy array or a Python number (values on
    the host, as ``Params.on_host`` gives), else ``jax.numpy``. A formula written against it
    serves traced code and host-side checks alike; on the host each ``jax.numpy`` operation
    would compile a program of its own, about 25 ms a process for every distinct one."""
    host = all(isinstance(x, (np.ndarray, np.generic, float, int)) for x in arrays)
    return np if host else jnp


class Params(eqx.Module):
    """Parameters of the TC-AACG walker (docs/model.md, "Conventions" and "Parameters").

    Fields (all float64 arrays of one common shape):
        m_b: hip mass [kg].  l: leg length [m].  g: gravity [m/s^2].
        b: hip-to-leg-mass distance of the (infinitesimal) swing leg [m], 0 < b <= l.
        k: ankle spring stiffness [N/m] (spring mode).
        r0: spring rest length = precompression [m], 0 <= r0 < l (spring mode).
        trig: trigger angle theta_trig [rad]: the spring is enabled once -theta_s < trig.
        slope: downhill slope gamma [rad].
        energy: energy per step E [J] of the impulsive pushoff (impulsive mode).
        mode: ``"spring"`` (the TC-AACG ankle spring), ``"impulsive"`` (Kuo 2002 pushoff
            of energy E at heel strike, rigid legs) or ``"passive"`` (rigid legs,
            no actuation). Static: it selects code, so it is not batched.
        pushoff_timing: when the impulsive pushoff acts (impulsive mode only; static):
            ``"pre"`` (the default: just before heel strike), ``"post"`` (after the collision,
            the front foot a unilateral contact: ``flight`` for any E > 0), ``"post_pinned"``
            (after the collision, the front foot pinned as in Kuo 2002) or ``"simultaneous"``
            (with the collision). Other modes take only the default.

    Building a ``Params`` from concrete values checks every field and raises
    ``ValueError`` naming the parameter and its valid range.
    """

    m_b: jax.Array
    l: jax.Array
    g: jax.Array
    b: jax.Array
    k: jax.Array
    r0: jax.Array
    trig: jax.Array
    slope: jax.Array
    energy: jax.Array
    mode: str = eqx.field(static=True)
    pushoff_timing: str = eqx.field(static=True)

    def __init__(
        self,
        *,
        m_b=1.0,
        l=1.0,
        g=9.81,
        b=0.5,
        k=100.0,
        r0=0.11,
        trig=-0.25,
        slope=0.0,
        energy=0.0,
        mode: str = "spring",
        pushoff_timing: str = "pre",
    ):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if pushoff_timing not in PUSHOFF_TIMINGS:
            raise ValueError(f"pushoff_timing must be one of {PUSHOFF_TIMINGS}, got {pushoff_timing!r}")
        if mode != "impulsive" and pushoff_timing != "pre":
            raise ValueError(f"pushoff_timing {pushoff_timing!r} needs mode='impulsive', got mode={mode!r}")
        values = dict(m_b=m_b, l=l, g=g, b=b, k=k, r0=r0, trig=trig, slope=slope, energy=energy)
        if all(_is_concrete(v) for v in values.values()):
            _check(values, mode)
            # Broadcast on the host and put on the device as they are: jax.numpy would compile
            # a program for the conversion and the broadcast (``namespace``).
            arrays = [
                jax.device_put(a) for a in np.broadcast_arrays(*(np.asarray(v, np.float64) for v in values.values()))
            ]
        else:
            arrays = jnp.broadcast_arrays(*(jnp.asarray(v, dtype=jnp.float64) for v in values.values()))
        for name, value in zip(values, arrays):
            setattr(self, name, value)
        self.mode = mode
        self.pushoff_timing = pushoff_timing

    @property
    def shape(self) -> tuple[int, ...]:
        """The batch shape shared by every field (``()`` for one walker)."""
        return self.m_b.shape

    @property
    def r0_eff(self) -> jax.Array:
        """Spring rest length that shapes the legs: r0 in spring mode, 0 for rigid legs."""
        return self.r0 if self.mode == "spring" else namespace(self.r0).zeros_like(self.r0)

    @property
    def energy_per_step(self) -> jax.Array:
        """Energy put in each step [J], the actuator's positive work: 1/2 k r0^2 (spring), E (impulsive, every
        pushoff timing: the trailing-leg impulse is sized so that its work is E), 0 (passive)."""
        if self.mode == "spring":
            return 0.5 * self.k * self.r0**2
        if self.mode == "impulsive":
            return self.energy
        return namespace(self.energy).zeros_like(self.energy)

    def on_host(self) -> "Params":
        """The same parameters as numpy arrays, for host-side formulas (``namespace``)."""
        return jax.tree_util.tree_map(np.asarray, self)

    def replace(self, **changes) -> "Params":
        """A copy with some fields changed (checked like a new ``Params``)."""
        fields = {name: getattr(self, name) for name in _FIELDS}
        fields["mode"] = self.mode
        fields["pushoff_timing"] = self.pushoff_timing
        fields.update(changes)
        return Params(**fields)

    def __getitem__(self, index) -> "Params":
        """The walker(s) at ``index`` of the batch."""
        return jax.tree_util.tree_map(lambda x: x[index], self)


def _check(values: dict, mode: str) -> None:
    """Raise ValueError naming the first parameter outside its valid range."""
    arrays = {name: np.asarray(v, dtype=np.float64) for name, v in values.items()}
    try:
        np.broadcast_shapes(*(a.shape for a in arrays.values()))
    except ValueError as err:
        shapes = {name: a.shape for name, a in arrays.items()}
        raise ValueError(f"parameter shapes do not broadcast together: {shapes}") from err
    relevant = {"k", "r0"} if mode == "spring" else {"energy"} if mode == "impulsive" else set()
    for name, (_, lo, hi, lo_open, hi_open, text) in _FIELDS.items():
        a = arrays[name]
        if not np.all(np.isfinite(a)):
            raise ValueError(f"parameter {name} must be finite; valid range: {text}; got {a}")
        if name in {"k", "r0", "energy"} and name not in relevant:
            continue
        hi_value = arrays["l"] if hi is None else hi
        bad = (a <= lo) if lo_open else (a < lo)
        bad = bad | ((a >= hi_value) if hi_open else (a > hi_value))
        if np.any(bad):
            worst = a[bad] if a.ndim else a
            raise ValueError(f"parameter {name} out of range: valid range {text}; got {worst}")
