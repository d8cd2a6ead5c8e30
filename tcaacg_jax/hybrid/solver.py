"""Numerical settings of every phase solve, as one static (hashable) configuration.

diffrax (with optimistix and lineax under it) is imported when a solve is first traced, not
with the package: a command whose programs are all saved (``programs.saved``) runs without it,
and importing it costs every process about 0.4 s.
"""

from typing import TYPE_CHECKING

import equinox as eqx
import jax
import jax.numpy as jnp

if TYPE_CHECKING:
    import diffrax


class SolverConfig(eqx.Module):
    """How phases are integrated and events located.

    Attributes:
        solver: a diffrax adaptive solver, or None (the default) for ``rk.Dopri8``: diffrax's
            Dopri8 with its stages unrolled, 3-5x cheaper per step and ~2.4x faster per map; at
            rtol 1e-11 Dopri8 takes ~6x fewer steps than Tsit5 or Dopri5 on this model.
        rtol, atol: step-size controller tolerances (default 1e-11, 1e-12: at 1e-10 the
            double-support energy drifts ~1e-9 relative over a stride).
        event_tol: tolerance of the event-time root find (``rootfind.Illinois``) [s]; the
            guard's value there is below a tenth of it.
        max_steps: solver steps allowed per phase segment.
        max_segments: single-support segments per step (each ends at an event: pushoff,
            heel-strike arming, spring stop, ...). Three suffice for an ordinary step.
        max_step_time: bound on a step's duration in units of sqrt(l/g); a step that has not
            struck by then fails with ``no_strike`` (``stall`` in double support).
        spring_steps: while the spring acts (SSP, double support) a step is at most
            1/spring_steps of the spring's period ``2 pi sqrt(m_b/k)``: a stiff spring can
            bounce r briefly through its stop (r < 0) between two steps, and a longer step
            would miss that event.
        adjoint: ``"forward"`` (``diffrax.ForwardMode``: ``jax.jacfwd``, ``jax.jvp`` and the
            forward-mode Newton solvers) or ``"reverse"`` (``RecursiveCheckpointAdjoint``:
            ``jax.grad``, ``jax.jacrev``).
    """

    solver: "diffrax.AbstractAdaptiveSolver | None" = eqx.field(static=True, default=None)
    rtol: float = eqx.field(static=True, default=1e-11)
    atol: float = eqx.field(static=True, default=1e-12)
    event_tol: float = eqx.field(static=True, default=1e-12)
    max_steps: int = eqx.field(static=True, default=2048)
    max_segments: int = eqx.field(static=True, default=8)
    max_step_time: float = eqx.field(static=True, default=10.0)
    spring_steps: int = eqx.field(static=True, default=16)
    adjoint: str = eqx.field(static=True, default="forward")

    def __check_init__(self):
        if self.adjoint not in ("forward", "reverse"):
            raise ValueError(f"adjoint must be 'forward' or 'reverse', got {self.adjoint!r}")
        for name in ("rtol", "atol", "event_tol", "max_step_time"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("max_steps", "max_segments"):
            if not getattr(self, name) >= 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")

    def solve(self, field, t0, t1, y0, args, guard=None, dtmax=None, ts=None):
        """Integrate ``field`` from t0 towards t1, stopping at the first downward zero of
        ``guard(t, y, args)``; ``t1 == t0`` is a no-op (used for finished batch members).

        Callers resolve every guard that is <= 0 at t0 before the solve, so a guard's value
        at t0 counts as positive: a segment that starts at the root of the previous event
        (the guard is then +-1e-16) would otherwise, if rounding made it <= 0, hide a
        crossing of any other guard in the first step (diffrax only fires on a sign change
        from > 0).

        Events are detected by the guard's sign at step ends, so an excursion shorter than a
        step goes unseen; ``dtmax`` bounds the step where that matters (the spring's
        oscillation, see ``spring_dtmax``). Without a guard, ``ts`` are output times (dense
        re-integration of a phase whose end is known)."""
        import diffrax

        from . import rk
        from .rootfind import Illinois

        adjoint = diffrax.ForwardMode() if self.adjoint == "forward" else diffrax.RecursiveCheckpointAdjoint()
        # Jitted for the reason ``rk.Dopri8`` jits the field: diffrax evaluates the guard at
        # every step's end and in each root-find iteration.
        guard = None if guard is None else jax.jit(guard)
        event = (
            None
            if guard is None
            else diffrax.Event(
                lambda t, y, args, **kwargs: jnp.where(t > t0, guard(t, y, args), jnp.maximum(guard(t, y, args), 1.0)),
                root_finder=Illinois(rtol=self.event_tol, atol=self.event_tol, ftol=0.1 * self.event_tol),
                direction=False,
            )
        )
        return diffrax.diffeqsolve(
            diffrax.ODETerm(field),
            rk.Dopri8() if self.solver is None else self.solver,
            t0=t0,
            t1=t1,
            # diffrax's start rule sees the wrapped term inside diffeqsolve and starts at 0.01.
            # Hairer's rule (~0.027 here) saved 7 % of the steps, but a longer first step can
            # jump over a guard's excursion just after the event that began the segment (the
            # guards start near zero): statuses changed on the reference test's random pool.
            dt0=None,
            y0=y0,
            args=args,
            event=event,
            saveat=diffrax.SaveAt(t1=True) if ts is None else diffrax.SaveAt(ts=ts),
            stepsize_controller=diffrax.PIDController(rtol=self.rtol, atol=self.atol, dtmax=dtmax),
            max_steps=self.max_steps,
            adjoint=adjoint,
            throw=False,
        )

    @staticmethod
    def ended_at_event(sol):
        """Whether the solve ``sol`` stopped at its guard's zero."""
        import diffrax

        return sol.result == diffrax.RESULTS.event_occurred

    @staticmethod
    def ran_to_end(sol):
        """Whether the solve ``sol`` reached t1 without an event."""
        import diffrax

        return sol.result == diffrax.RESULTS.successful

    def spring_dtmax(self, p):
        """Longest solver step while the spring acts [s]."""
        return 2 * jnp.pi * jnp.sqrt(p.m_b / p.k) / self.spring_steps
