"""The design problems of `optimize.optimize_design`: an objective and constraint
margins, with their Jacobians, in normalised design coordinates.

`AbstractProblem` is what the optimizer asks of a problem; `DesignProblem` (the
deterministic margins of the simulation) and `RobustProblem` (a chance constraint
under the case's dispersions) are its two final implementations."""

from .._chance import MAX_DRAWS as MAX_DRAWS
from .._chance import MAX_VERIFICATION_SAMPLES as MAX_VERIFICATION_SAMPLES
from .._chance import ChanceConstraint as ChanceConstraint
from .._chance import confirmable_estimate as confirmable_estimate
from ._base import AbstractProblem as AbstractProblem
from ._coordinates import DesignSpace as DesignSpace
from ._coordinates import design_coordinates as design_coordinates
from ._coordinates import design_values as design_values
from ._deterministic import DesignProblem as DesignProblem
from ._robust import MAX_CORRECTIONS as MAX_CORRECTIONS
from ._robust import ROBUST_CONSTRAINTS as ROBUST_CONSTRAINTS
from ._robust import RobustProblem as RobustProblem
