"""Internals that `optimize`, the tests, the notebooks and the benchmarks use (as
``equinox.internal``): documented here, with no promise of stability. Everything
else a user needs is in `deployjax` itself."""

import importlib

from ._casefile.measurements import MeasurementError as MeasurementError
from ._casefile.measurements import read_measurements as read_measurements
from ._casefile.read import DEFAULT_CASE_FILE as DEFAULT_CASE_FILE
from ._casefile.schema import ATMOSPHERE_MODELS as ATMOSPHERE_MODELS
from ._casefile.schema import SECTION_KEYS as SECTION_KEYS
from ._casefile.schema import TABLES as TABLES
from ._casefile.schema import TOP_LEVEL_KEYS as TOP_LEVEL_KEYS
from ._engine.simulate import _simulate_jit as simulate_jit
from ._engine.simulate import prepare_simulation as prepare_simulation
from ._engine.tangent import ELASTIC_OUTPUTS as ELASTIC_OUTPUTS
from ._engine.tangent import INFLATION_OUTPUTS as INFLATION_OUTPUTS
from ._engine.tangent import ResultTangent as ResultTangent
from ._engine.tangent import _result_tangent as result_tangent
from ._engine.tracking import close as close_tracker
from ._engine.tracking import interval_minimum as interval_minimum
from ._engine.tracking import tracking_solver as tracking_solver
from ._model.atmosphere import ATMOSPHERES as ATMOSPHERES
from ._model.case import require_case as require_case
from ._model.dynamics import segment_at as segment_at
from ._model.dynamics import tension_and_rate as tension_and_rate
from ._model.dynamics import tension_curvature as tension_curvature
from ._model.dynamics import unfurled_mass_to as unfurled_mass_to
from ._model.dynamics import vector_field as vector_field
from ._model.systems import DEFAULT_DROGUE_STROKE as DEFAULT_DROGUE_STROKE
from ._model.weights import CALIBRATED_EJECTION_VELOCITY as CALIBRATED_EJECTION_VELOCITY
from ._model.weights import CALIBRATED_PACK_WEIGHT as CALIBRATED_PACK_WEIGHT
from ._model.weights import MORTAR_WEIGHT_TABLE as MORTAR_WEIGHT_TABLE
from ._model.weights import dynamic_pressure_at_start as dynamic_pressure_at_start
from ._model.weights import main_pack_weight as main_pack_weight
from ._runtime.cache import PATCHED_JAX_VERSION as PATCHED_JAX_VERSION
from ._runtime.checks import checks_as_nan as checks_as_nan
from ._runtime.distributed import local_environments as local_environments
from ._runtime.distributed import run_local_processes as run_local_processes
from ._runtime.files import _compile_lock as compile_lock
from ._runtime.keys import CPU_COMPILER_OPTIONS as CPU_COMPILER_OPTIONS
from ._runtime.keys import compiler_options as compiler_options
from ._runtime.store import BoundCalls as BoundCalls
from ._studies.failure import smoothed_failures as smoothed_failures
from ._studies.failure import snatch_shortfall as snatch_shortfall
from ._studies.gradient import _value_and_gradient as value_and_gradient_program
from ._studies.sensitivity import DIFFERENTIABLE_OUTPUTS as DIFFERENTIABLE_OUTPUTS
from ._studies.sensitivity import reported_paths as reported_paths
from ._studies.sensitivity import result_jacobian as result_jacobian
from ._types import BoolScalar as BoolScalar
from ._types import IntScalar as IntScalar
from ._types import State as State

# The renamed private names are re-exported through __all__ (ruff keeps them).
__all__ = [
    "compile_lock",
    "simulate_jit",
    "result_tangent",
    "value_and_gradient_program",
    "close_tracker",
]

#: The command line's names, imported when first asked for (module ``__getattr__``):
#: ``import optimize`` (which imports this module) loads no CLI code and no argparse.
_CLI_NAMES = {
    "cli_parser": ("main", "_parser"),
    "write_outputs": ("common", "_write_outputs"),
    "main": ("main", "main"),
    "deliver_swallowed_interrupts": ("main", "_deliver_swallowed_interrupts"),
    "OutputError": ("outputs", "OutputError"),
    "check_outputs": ("outputs", "check_outputs"),
    "plot_formats": ("outputs", "plot_formats"),
}


def __getattr__(name: str):
    if name in _CLI_NAMES:
        module, attribute = _CLI_NAMES[name]
        return getattr(importlib.import_module(f"deployjax._cli.{module}"), attribute)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
