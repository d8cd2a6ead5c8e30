"""Step outcomes: the failure codes of docs/model.md ("Status codes") as small integers.

A step that fails carries its code in ``StepInfo.status``; everything else it returns is a
finite placeholder, so one failing member of a batch never disturbs the others.
"""

import enum


class Status(enum.IntEnum):
    OK = 0
    FALL_BACK = 1  # the stance leg stops before the apex
    FLIGHT = 2  # a leg load turns tensile, or the spring is spent before heel strike
    STALL = 3  # the collision cannot happen, or double support does not end in a liftoff
    LATE_LIFTOFF = 4  # liftoff with the hip already past the front toe
    NO_STRIKE = 5  # no heel strike within the step time bound
    NONFINITE = 6  # a non-finite number appeared (bad input state or a diverging solve)
    SOLVER = 7  # the ODE solver failed (max_steps reached, step size collapsed)
    INVALID_STATE = 8  # the start state is not on the Poincare section
    APERIODIC = 9  # (attractor search) walks, but settles to no period in 1, 2, 4, 8


STATUS_NAMES = tuple(s.name.lower() for s in Status)


def status_name(code) -> str:
    """The lower-case name of a status code (``0 -> "ok"``)."""
    return STATUS_NAMES[int(code)]


class PushoffClass(enum.IntEnum):
    """The paper's Fig. 3 regions (docs/model.md, "Pushoff classes (R1, R2, R3)")."""

    NONE = 0  # R1: the spring is not enabled during single support
    TRIG = 1  # R2 only: enabled in single support, not extending before heel strike
    EXT = 2  # R3: the spring extends in single support


PUSHOFF_CLASS_NAMES = tuple(c.name.lower() for c in PushoffClass)
