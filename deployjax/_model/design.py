"""The ``[optimize]`` table: settings of the design optimizer that belong to a case.

The simulation never reads these; the ``optimize`` package does (deployjax does not
import it). They live in the case so that a case file states its whole design problem:
the requirements (``[constraints]``), the objective's structural allowance and the
extra design variables.
"""

import equinox as eqx
import numpy as np

from .._types import FloatScalar
from .leaf import as_leaf

__all__ = [
    "DEFAULT_STRUCTURE_WEIGHT_PER_REACTION_LOAD",
    "DesignVariable",
    "OptimizeSettings",
]

#: The default structural allowance (N of structure per N of peak reaction load):
#: 1 N per kN. A mortar mount, its backup structure and local reinforcement are sized
#: by the peak reaction load; for a bending-sized aluminium bracket about 0.3 m long
#: with a safety factor of 1.5 this is of order 1e-3 N/N (about 25 times a pure
#: tension member, rho g L / sigma = 4e-5 N/N). Set it for your vehicle.
DEFAULT_STRUCTURE_WEIGHT_PER_REACTION_LOAD = 1.0e-3


class DesignVariable(eqx.Module):
    """A numeric case parameter freed as a design variable, within bounds.

    Attributes:
        parameter: its parameter path, e.g. ``"parachute.sections[0].pressure_parameter"``
            (static).
        low, high: the bounds (in the parameter's units), ``low < high``. When
            ``low > 0`` the optimizer searches on a logarithmic scale.
    """

    parameter: str = eqx.field(static=True)
    low: FloatScalar = eqx.field(converter=as_leaf)
    high: FloatScalar = eqx.field(converter=as_leaf)

    def __check_init__(self):
        low, high = np.asarray(self.low), np.asarray(self.high)
        if low.ndim == 0 and high.ndim == 0 and not low < high:
            raise ValueError(
                f"design variable {self.parameter!r}: low must be < high, got "
                f"low={float(low)!r}, high={float(high)!r}"
            )


class OptimizeSettings(eqx.Module):
    """The case's ``[optimize]`` table.

    Attributes:
        structure_weight_per_reaction_load: weight of the vehicle structure needed to
            carry the peak reaction load on the vehicle, per unit load (N/N); the
            objective is the system's hardware weight plus this times the reaction
            load of eq. (9). Default
            [`DEFAULT_STRUCTURE_WEIGHT_PER_REACTION_LOAD`][deployjax.DEFAULT_STRUCTURE_WEIGHT_PER_REACTION_LOAD].
        variables: extra design variables (``[[optimize.variables]]``), besides each
            system's own (mortar ejection velocity; drogue drag area; rocket total
            impulse and thrust).
    """

    structure_weight_per_reaction_load: FloatScalar = eqx.field(
        converter=as_leaf, default=DEFAULT_STRUCTURE_WEIGHT_PER_REACTION_LOAD
    )
    variables: tuple[DesignVariable, ...] = ()
