"""Gradient-based design of a deployment system by sequential quadratic programming.

The problem: minimize the objective (`optimize.objective`, system weight plus
reaction-load structure) over the design variables, within their bounds, subject to
the constraint margins of `optimize.constraint_margins` being >= 0.

Method:

1. **SQP** in normalised coordinates ``z`` in [0, 1] (logarithmic between positive
   bounds), objective divided by its starting value, margins by their scales. Each
   step solves a small dense QP (the damped BFGS model of the Lagrangian, the
   linearized margins, the bounds and a trust region; Goldfarb-Idnani's dual
   active-set method, with the linearized violations penalized in l1 where they
   cannot be met: Fletcher's Sl1QP) and accepts or rejects it by the l1 merit
   function, with a second-order correction where the margins' curvature spoils
   a step (`_state`, `_qp`). The problems have one to a few variables, bounds and
   a few smooth inequality constraints with exact gradients: an SQP takes a
   handful of evaluations where the former augmented Lagrangian (projected L-BFGS
   inner solves, optax) took 50-150 (docs/performance-history.md).
   Value and gradient come from forward-mode passes through the diffrax simulation,
   one ``jax.jvp`` per design variable, by the program that minimum designs share
   (``optimize._evaluator``), compiled once per case structure.
   The margins are the simulation's own: min T_V is the exact continuous-time
   minimum with its envelope-theorem derivative, smooth except where the location of
   the minimum jumps from one local minimum to another. The iteration is a
   state machine (`_state`: ``init``, ``step``, ``terminate``, as optimistix's
   iterative solvers), the state carried from step to step.
2. **Polish**: Gauss-Newton projection of the iterate onto the active constraints
   (those with a positive QP multiplier or a near-zero margin), to a margin of 1e-8 of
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
