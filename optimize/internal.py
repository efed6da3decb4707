"""Internals of `optimize` that the tests and benchmarks use (as
``equinox.internal``): no promise of stability."""

from ._evaluator import Evaluator as Evaluator
from ._problem import DesignProblem as DesignProblem
from ._robust import RobustProblem as RobustProblem
