"""tcaacg_jax: the triggering-controlled ankle-actuated compass gait walker in JAX."""

import jax

jax.config.update("jax_enable_x64", True)

from .params import MODES, Params  # noqa: E402
from .poincare import StepInfo, check_state, map_batch, poincare_map  # noqa: E402
from .solver import SolverConfig  # noqa: E402
from .status import PUSHOFF_CLASS_NAMES, STATUS_NAMES, PushoffClass, Status, status_name  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "MODES",
    "PUSHOFF_CLASS_NAMES",
    "STATUS_NAMES",
    "Params",
    "PushoffClass",
    "SolverConfig",
    "Status",
    "StepInfo",
    "check_state",
    "map_batch",
    "poincare_map",
    "status_name",
]
