"""Type stub of optimize's public names: what ``__init__.py`` loads when first used
(lazy_loader.attach_stub reads the ``from . import`` lines below)."""

from ._constraints import CONSTRAINTS as CONSTRAINTS
from ._constraints import constraint_margins as constraint_margins
from ._constraints import exact_margins as exact_margins
from ._constraints import margins_from_result as margins_from_result
from ._minimum import DESIGN_VARIABLES as DESIGN_VARIABLES
from ._minimum import MinimumDesign as MinimumDesign
from ._minimum import minimum_design as minimum_design
from ._objective import objective as objective
from ._objective import weight_breakdown as weight_breakdown
from ._optimizer import TERMINATIONS as TERMINATIONS
from ._optimizer import Iteration as Iteration
from ._optimizer import OptimizedDesign as OptimizedDesign
from ._optimizer import optimize_design as optimize_design
from ._plot import plot_convergence as plot_convergence
from ._plot import plot_designs as plot_designs
from ._plot import plot_sweep as plot_sweep
from ._plot import plot_weights as plot_weights
from ._problem import ROBUST_CONSTRAINTS as ROBUST_CONSTRAINTS
from ._problem import ChanceConstraint as ChanceConstraint
from ._sweeps import SWEEPS as SWEEPS
from ._trade import Sweep as Sweep
from ._trade import TradeStudy as TradeStudy
from ._trade import sweep as sweep
from ._trade import trade_study as trade_study
from ._variables import SYSTEM_VARIABLES as SYSTEM_VARIABLES
from ._variables import design_variables as design_variables
