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
from ._constants import STANDARD_GRAVITY as STANDARD_GRAVITY  # noqa: E402
from ._parachute import Bag as Bag, Parachute as Parachute, Section as Section  # noqa: E402
from ._systems import (  # noqa: E402
    AbstractExtractionSystem as AbstractExtractionSystem,
    Drogue as Drogue,
    Mortar as Mortar,
    Rocket as Rocket,
)
from ._vehicle import Flight as Flight, Planet as Planet, Vehicle as Vehicle  # noqa: E402

__version__ = "0.1.0"
