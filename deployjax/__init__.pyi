"""Type stub of deployjax's public names: what ``__init__.py`` loads when first used
(lazy_loader.attach_stub reads the ``from . import`` lines below)."""

# Made when first asked for (deployjax._engine.simulate): the two diffrax adjoints.
import diffrax

from ._casefile.errors import CaseError as CaseError
from ._casefile.read import case_from_dict as case_from_dict
from ._casefile.read import default_case as default_case
from ._casefile.read import default_case_text as default_case_text
from ._casefile.read import load_case as load_case
from ._casefile.read import loads_case as loads_case
from ._casefile.validate import check_design_variable as check_design_variable
from ._casefile.validate import physical_range as physical_range
from ._casefile.write import case_to_dict as case_to_dict
from ._casefile.write import dumps_case as dumps_case
from ._casefile.write import save_case as save_case
from ._engine.result import SNATCH_EVENTS as SNATCH_EVENTS
from ._engine.result import DeploymentResult as DeploymentResult
from ._engine.result import Samples as Samples
from ._engine.result import Series as Series
from ._engine.simulate import canonical_case as canonical_case
from ._engine.simulate import simulate as simulate
from ._engine.simulate import simulate_case as simulate_case
from ._engine.status import STATUS_NAMES as STATUS_NAMES
from ._engine.status import Status as Status
from ._engine.status import status_code as status_code
from ._engine.status import status_from_code as status_from_code
from ._engine.status import status_name as status_name
from ._engine.status import status_names as status_names
from ._engine.tangent import differentiable_outputs as differentiable_outputs
from ._model.atmosphere import AbstractAtmosphere as AbstractAtmosphere
from ._model.atmosphere import ConstantAtmosphere as ConstantAtmosphere
from ._model.atmosphere import MarsAtmosphere as MarsAtmosphere
from ._model.atmosphere import US1976Atmosphere as US1976Atmosphere
from ._model.case import Case as Case
from ._model.case import Constraints as Constraints
from ._model.case import Deployment as Deployment
from ._model.case import Simulation as Simulation
from ._model.constants import STANDARD_GRAVITY as STANDARD_GRAVITY
from ._model.design import (
    DEFAULT_STRUCTURE_WEIGHT_PER_REACTION_LOAD as DEFAULT_STRUCTURE_WEIGHT_PER_REACTION_LOAD,
)
from ._model.design import DesignVariable as DesignVariable
from ._model.design import OptimizeSettings as OptimizeSettings
from ._model.dispersion import AbstractDispersion as AbstractDispersion
from ._model.dispersion import LognormalDispersion as LognormalDispersion
from ._model.dispersion import NormalDispersion as NormalDispersion
from ._model.dispersion import TruncatedNormalDispersion as TruncatedNormalDispersion
from ._model.dispersion import UniformDispersion as UniformDispersion
from ._model.dynamics import AbstractDynamics as AbstractDynamics
from ._model.dynamics import FlightDynamics as FlightDynamics
from ._model.dynamics import Forces as Forces
from ._model.dynamics import GroundTestDynamics as GroundTestDynamics
from ._model.dynamics import Segment as Segment
from ._model.dynamics import deployment_forces as deployment_forces
from ._model.dynamics import ground_test_forces as ground_test_forces
from ._model.dynamics import segment_at as segment_at
from ._model.dynamics import tension_profile as tension_profile
from ._model.dynamics import unfurled_mass_to as unfurled_mass_to
from ._model.inflation import Inflation as Inflation
from ._model.parachute import Bag as Bag
from ._model.parachute import Parachute as Parachute
from ._model.parachute import Section as Section
from ._model.paths import ParameterPathError as ParameterPathError
from ._model.paths import get_parameter as get_parameter
from ._model.paths import gradient_by_path as gradient_by_path
from ._model.paths import parameter_paths as parameter_paths
from ._model.paths import set_parameter as set_parameter
from ._model.paths import set_parameters as set_parameters
from ._model.relations import EjectionBalance as EjectionBalance
from ._model.relations import drogue_weight as drogue_weight
from ._model.relations import flight_ejection_balance as flight_ejection_balance
from ._model.relations import flight_ejection_feasible as flight_ejection_feasible
from ._model.relations import flight_ejection_velocity as flight_ejection_velocity
from ._model.relations import mortar_reaction_load as mortar_reaction_load
from ._model.relations import rocket_weight as rocket_weight
from ._model.resistance import unfurling_resistance as unfurling_resistance
from ._model.snatch import Hold as Hold
from ._model.snatch import Snatch as Snatch
from ._model.snatch import SnatchForces as SnatchForces
from ._model.snatch import snatch_forces as snatch_forces
from ._model.systems import SYSTEMS as SYSTEMS
from ._model.systems import AbstractExtractionSystem as AbstractExtractionSystem
from ._model.systems import Drogue as Drogue
from ._model.systems import Mortar as Mortar
from ._model.systems import Rocket as Rocket
from ._model.vehicle import Flight as Flight
from ._model.vehicle import Planet as Planet
from ._model.vehicle import Vehicle as Vehicle
from ._model.weights import MortarWeightModel as MortarWeightModel
from ._model.weights import mortar_weight as mortar_weight
from ._model.weights import mortar_weight_extrapolating as mortar_weight_extrapolating
from ._model.weights import reaction_load as reaction_load
from ._model.weights import system_weight as system_weight
from ._model.weights import system_weight_extrapolating as system_weight_extrapolating
from ._plot.deployment import plot_deployment as plot_deployment
from ._plot.deployment import plot_monte_carlo as plot_monte_carlo
from ._runtime.cache import enable_cache as enable_cache
from ._runtime.distributed import initialize_distributed as initialize_distributed
from ._runtime.monitoring import store_statistics as store_statistics
from ._runtime.store import StoredFunction as StoredFunction
from ._runtime.store import stored_jit as stored_jit
from ._studies.draws import draw_samples as draw_samples
from ._studies.failure import FAILURE_MODES as FAILURE_MODES
from ._studies.failure import SMOOTHING as SMOOTHING
from ._studies.failure import failure_modes as failure_modes
from ._studies.failure_sensitivity import failure_sensitivity as failure_sensitivity
from ._studies.fit import FitResult as FitResult
from ._studies.fit import FittedSection as FittedSection
from ._studies.fit import fit_resistance as fit_resistance
from ._studies.gradient import Gradient as Gradient
from ._studies.gradient import gradient as gradient
from ._studies.groundtest import TwoPointRoot as TwoPointRoot
from ._studies.groundtest import TwoPointSolution as TwoPointSolution
from ._studies.groundtest import local_derivatives as local_derivatives
from ._studies.groundtest import resistance_from_motion as resistance_from_motion
from ._studies.groundtest import simulate_ground_test as simulate_ground_test
from ._studies.groundtest import two_point_solution as two_point_solution
from ._studies.montecarlo import DispersionWarning as DispersionWarning
from ._studies.montecarlo import monte_carlo as monte_carlo
from ._studies.montecarlo import unread_dispersions as unread_dispersions
from ._studies.sensitivity import sensitivities as sensitivities
from ._studies.statistics import MonteCarloResult as MonteCarloResult
from ._studies.statistics import wilson_interval as wilson_interval
from ._types import FloatScalar as FloatScalar
from ._types import FloatScalarLike as FloatScalarLike

FORWARD_MODE: diffrax.ForwardMode
REVERSE_MODE: diffrax.RecursiveCheckpointAdjoint
__version__: str
