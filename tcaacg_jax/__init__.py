"""tcaacg_jax: the triggering-controlled ankle-actuated compass gait walker in JAX."""

import os
from importlib.metadata import version

import equinox._errors
import jax

jax.config.update("jax_enable_x64", True)
# Failures are data here (status codes), and a vmapped batch carries failing walkers whose NaNs
# reach Equinox's and Lineax's runtime checks (``eqx.error_if``): raised, Equinox's default, one
# failing lane would end its whole batch (a sweep, a find_gait). So those checks give NaNs, unless
# the environment sets ``EQX_ON_ERROR``. Equinox reads the variable below whenever a check is traced.
if "EQX_ON_ERROR" not in os.environ:
    equinox._errors.EQX_ON_ERROR = "nan"

from .hybrid.programs import prefer_elemental_emitters  # noqa: E402

# XLA:CPU compiles this model twice as fast with its elemental emitters (hybrid/programs.py).
prefer_elemental_emitters()

from .analysis.atlas import sweep, to_dataset  # noqa: E402
from .analysis.attractors import Attractor, attractor, attractors_batch  # noqa: E402
from .analysis.basins import Basin, atlas_basins, basin_lengths, basin_slice, basins_batch  # noqa: E402
from .analysis.continuation import Continuation, ContinuationSettings, continue_branch  # noqa: E402
from .analysis.gait import FixedPoint, fixed_point, return_map  # noqa: E402
from .analysis.optimisation import (  # noqa: E402
    OPT_STATUS_NAMES,
    Evaluation,
    OptimiseSettings,
    Optimum,
    OptStatus,
    evaluate,
    optimise,
)
from .analysis.pareto import compare_fronts, pareto_front, stable_gaits  # noqa: E402
from .analysis.search import Gait, find_gait  # noqa: E402
from .analysis.sensitivity import SMOOTHNESS_NAMES, GaitMetrics, Smoothness, gait_fixed_point, gait_metrics  # noqa: E402
from .hybrid.poincare import StepInfo, check_state, map_batch, poincare_map  # noqa: E402
from .hybrid.solver import SolverConfig  # noqa: E402
from .hybrid.trajectory import Stride, simulate, stride  # noqa: E402
from .model.energy import double_support_energy, hip_energy, single_support_energy  # noqa: E402
from .model.heel_strike import heel_strike, impulsive_pushoff, post_collision_spring_rate  # noqa: E402
from .model.params import MODES, Params  # noqa: E402
from .model.status import PUSHOFF_CLASS_NAMES, STATUS_NAMES, PushoffClass, Status, status_name  # noqa: E402
from .paper.figures import make_figures  # noqa: E402
from .plots.animation import animate  # noqa: E402

__version__ = version("tcaacg_jax")

__all__ = [
    "Attractor",
    "Basin",
    "Continuation",
    "ContinuationSettings",
    "Evaluation",
    "FixedPoint",
    "Gait",
    "GaitMetrics",
    "MODES",
    "OPT_STATUS_NAMES",
    "OptimiseSettings",
    "Optimum",
    "OptStatus",
    "Params",
    "PUSHOFF_CLASS_NAMES",
    "PushoffClass",
    "Smoothness",
    "SMOOTHNESS_NAMES",
    "SolverConfig",
    "Status",
    "STATUS_NAMES",
    "StepInfo",
    "Stride",
    "animate",
    "atlas_basins",
    "attractor",
    "attractors_batch",
    "basin_lengths",
    "basin_slice",
    "basins_batch",
    "check_state",
    "compare_fronts",
    "continue_branch",
    "double_support_energy",
    "evaluate",
    "find_gait",
    "fixed_point",
    "gait_fixed_point",
    "gait_metrics",
    "heel_strike",
    "hip_energy",
    "impulsive_pushoff",
    "make_figures",
    "map_batch",
    "optimise",
    "pareto_front",
    "poincare_map",
    "post_collision_spring_rate",
    "return_map",
    "simulate",
    "single_support_energy",
    "stable_gaits",
    "status_name",
    "stride",
    "sweep",
    "to_dataset",
]
