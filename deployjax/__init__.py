"""deployjax: differentiable analysis of parachute deployment (NASA TN D-5619)."""

import jax

# The report's dynamics need float64 (deployment times to 1e-6 relative, gradients
# checked against finite differences). Enabled before any array is created.
jax.config.update("jax_enable_x64", True)

from ._atmosphere import (  # noqa: E402
    AbstractAtmosphere as AbstractAtmosphere,
    ConstantAtmosphere as ConstantAtmosphere,
    MarsAtmosphere as MarsAtmosphere,
    US1976Atmosphere as US1976Atmosphere,
)
from ._case import (  # noqa: E402
    Case as Case,
    Constraints as Constraints,
    Deployment as Deployment,
    Simulation as Simulation,
)
from ._casefile import (  # noqa: E402
    CaseError as CaseError,
    case_from_dict as case_from_dict,
    case_to_dict as case_to_dict,
    default_case as default_case,
    default_case_text as default_case_text,
    dumps_case as dumps_case,
    load_case as load_case,
    loads_case as loads_case,
    save_case as save_case,
)
from ._constants import STANDARD_GRAVITY as STANDARD_GRAVITY  # noqa: E402
from ._parachute import Bag as Bag, Parachute as Parachute, Section as Section  # noqa: E402
from ._paths import (  # noqa: E402
    ParameterPathError as ParameterPathError,
    get_parameter as get_parameter,
    gradient_by_path as gradient_by_path,
    parameter_paths as parameter_paths,
    set_parameter as set_parameter,
    set_parameters as set_parameters,
)
from ._plot import plot_deployment as plot_deployment  # noqa: E402
from ._sensitivity import sensitivities as sensitivities  # noqa: E402
from ._simulate import (  # noqa: E402
    DeploymentResult as DeploymentResult,
    Series as Series,
    simulate as simulate,
    simulate_case as simulate_case,
)
from ._status import Status as Status, status_name as status_name  # noqa: E402
from ._systems import (  # noqa: E402
    AbstractExtractionSystem as AbstractExtractionSystem,
    Drogue as Drogue,
    Mortar as Mortar,
    Rocket as Rocket,
)
from ._dynamics import (  # noqa: E402
    Forces as Forces,
    Segment as Segment,
    deployment_forces as deployment_forces,
    segment_at as segment_at,
    tension_profile as tension_profile,
    unfurled_mass_to as unfurled_mass_to,
)
from ._resistance import unfurling_resistance as unfurling_resistance  # noqa: E402
from ._vehicle import Flight as Flight, Planet as Planet, Vehicle as Vehicle  # noqa: E402

__version__ = "0.1.0"
