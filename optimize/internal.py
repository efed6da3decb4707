"""Internals of `optimize` that the tests and benchmarks use (as
``equinox.internal``): no promise of stability."""

from ._evaluator import Evaluator as Evaluator
from ._optimizer._qp import elastic_step as elastic_step
from ._optimizer._qp import solve_qp as solve_qp
from ._problem import AbstractProblem as AbstractProblem
from ._problem import DesignProblem as DesignProblem
from ._problem import RobustProblem as RobustProblem
from ._problem import design_coordinates as design_coordinates
from ._problem import design_values as design_values
