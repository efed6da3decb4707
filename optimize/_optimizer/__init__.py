"""Gradient-based design of a deployment system with optax.

The problem: minimize the objective (`optimize.objective`, system weight plus
reaction-load structure) over the design variables, within their bounds, subject to
the constraint margins of `optimize.constraint_margins` being >= 0.

Method:

1. **Augmented Lagrangian** (Powell-Hestenes-Rockafellar, for inequalities) of the
   scaled objective and margins, minimized by projected L-BFGS (optax's
   ``scale_by_lbfgs`` with Armijo backtracking) in normalised coordinates ``z`` in
   [0, 1] (logarithmic between positive bounds); multipliers are
   updated after each inner run and the penalty grows when the violation does not
   shrink, so the iterates converge onto the constraint boundary rather than near it.
   Value and gradient come from forward-mode passes through the diffrax simulation,
   one ``jax.jvp`` per design variable, by the program that minimum designs share
   (``optimize._evaluator``), compiled once per case structure.
   The margins are the simulation's own: min T_V is the exact continuous-time
   minimum with its envelope-theorem derivative, smooth except where the location of
   the minimum jumps from one local minimum to another. The outer iteration is a
   state machine (`_state`: ``init``, ``step``, ``terminate``, as optimistix's
   iterative solvers), the state carried from step to step.
2. **Polish**: Gauss-Newton projection of the iterate onto the active constraints
   (those with a positive multiplier or a near-zero margin), to a margin of 1e-8 of
   each constraint's scale.
3. **Verification**: the simulation's margins at the polished point itself (the
   compiled evaluator's values, the same simulation as `optimize.exact_margins`
   without compiling the plain one too). A design
   that fails it is replaced by the point closest to it, on the segment to the best
   feasible iterate, that passes (bisection); with no feasible iterate at all the
   result is reported infeasible: the iterate that violates the fewest constraints
   (then the least), with every violated constraint and its margin. A design
   reported feasible always passes the simulation (the tests check it with
   `optimize.exact_margins`).

Robust design (``failure_probability``, `optimize._problem.RobustProblem`: the
smoothed failure probability over fixed draws, by forward mode) runs the same
method, first on a subset of the draws, then verifies the design by an independent
Monte Carlo and calibrates the surrogate's target against it (`_calibrate`).
"""

from ._design import optimize_design as optimize_design
from ._result import Iteration as Iteration
from ._result import OptimizedDesign as OptimizedDesign
from ._terminations import TERMINATIONS as TERMINATIONS
