"""Internals of `optimize` that the tests and benchmarks use (as
``equinox.internal``): no promise of stability."""

from ._evaluator import Evaluator as Evaluator
from ._problem import DesignProblem as DesignProblem
from ._problem import _design_coordinates as design_coordinates
from ._problem import _design_values as design_values
from ._robust import RobustProblem as RobustProblem

# The renamed private names are re-exported through __all__ (ruff keeps them).
__all__ = ["design_coordinates", "design_values"]
