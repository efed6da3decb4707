"""`optimize.optimize_design`: the problem, the solves and the reported design."""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from deployjax import (
    Case,
    DesignVariable,
    get_parameter,
    reaction_load,
    set_parameters,
)

from .._arguments import check_integer, check_positive, require_case
from .._objective import weight_breakdown
from .._problem import (
    AbstractProblem,
    ChanceConstraint,
    DesignProblem,
    RobustProblem,
)
from .._variables import design_variables
from ._calibrate import robust_design
from ._result import Iteration, OptimizedDesign
from ._solve import Solution, solve
from ._state import Options

#: Scaled margin below which a constraint counts as active.
_ACTIVE = 1e-4


def optimize_design(
    case: Case,
    *,
    system: str | None = None,
    variables: tuple[DesignVariable, ...] | None = None,
    start: Mapping[str, float] | None = None,
    failure_probability: float | ChanceConstraint | None = None,
    max_iterations: int = 400,
    max_step: float = 0.1,
    tolerance: float = 1e-6,
    callback: Callable[[Iteration], None] | None = None,
    verification_callback: Callable[[int, int], None] | None = None,
) -> OptimizedDesign:
    """The lightest design of ``system`` that meets the case's ``[constraints]``, or
    with ``failure_probability``, the lightest whose probability of failure under
    the case's ``[[dispersions]]`` is at most that.

    Args:
        case: the case; its ``[constraints]`` are the requirements and its
            ``[optimize]`` table the structural allowance and extra variables.
        system: the system to design (default ``case.deployment.system``).
        variables: the design variables (default
            [`optimize.design_variables`][optimize.design_variables]).
        start: starting values by path (default: the case's values, clipped into the
            bounds).
        failure_probability: robust design: the largest allowed failure probability
            P, or a [`optimize.ChanceConstraint`][optimize.ChanceConstraint] with the
            draws and the verification settings. The constraints are then the smoothed
            failure probability (slack lines, stall or lateness, the ``any`` mode of
            [`deployjax.monte_carlo`][deployjax.monte_carlo]) over a fixed batch of
            draws (common random numbers) at most P, and the nominal reaction load; the
            design is then verified by an independent Monte-Carlo run
            (``robust["verification"]`` of the result). If that run does not confirm P
            (its 95 % interval above or around P), the surrogate's target is lowered and
            the design re-optimized, up to three times; a design whose verification
            interval lies above P is reported infeasible.
        max_iterations: most evaluations (value and gradient) of the SQP,
            rejected trials and corrections included (per optimization round).
        max_step: the first trust-region radius, the longest first step in
            normalised coordinates (the bounds are 0 and 1).
        tolerance: convergence tolerance: the SQP step's length (normalised
            coordinates) and the scaled violation.
        callback: called with every [`Iteration`][optimize.Iteration] (progress bars).
        verification_callback: robust design: called with (samples done, samples)
            during each verifying Monte-Carlo run (progress bars).

    See `optimize._optimizer` for the method. Compiles once per case structure and
    set of design variables (the store keeps the programs for the next process);
    then each iteration is one forward-mode pass per design variable (robust: over
    every draw). docs/performance-history.md has the figures.
    """
    require_case(case)
    # The command line's ranges (--max-iterations).
    max_iterations = check_integer("max_iterations", max_iterations, 1, 10**6)
    max_step = check_positive("max_step", max_step)
    tolerance = check_positive("tolerance", tolerance)
    if system is not None:
        case = case.with_system(system)
    system = case.deployment.system
    if variables is None:
        variables = design_variables(case, system)
    if not variables:
        raise ValueError("no design variables")
    if failure_probability is not None and not isinstance(
        failure_probability, ChanceConstraint
    ):
        failure_probability = ChanceConstraint(failure_probability)
    problem: DesignProblem | RobustProblem
    if failure_probability is None:
        problem = DesignProblem(case, tuple(variables))
    else:
        problem = RobustProblem(
            case, tuple(variables), failure_probability, verification_callback
        )
    start = dict(start or {})
    unknown = set(start) - set(problem.paths)
    if unknown:
        raise ValueError(f"start: not design variables: {sorted(unknown)}")
    values = [
        float(start[p]) if p in start else float(get_parameter(case, p))
        for p in problem.paths
    ]
    z = problem.coordinates(values)
    options = Options(max_iterations, max_step, tolerance, callback)
    if isinstance(problem, DesignProblem):
        return design_result(problem, system, solve(problem, z, options))
    z, margins, robust, latest = robust_design(problem, z, options)
    return design_result(problem, system, latest, z, margins, robust)


def design_result(
    problem: AbstractProblem,
    system: str,
    solution: Solution,
    z: np.ndarray | None = None,
    margins: dict[str, float] | None = None,
    robust: dict | None = None,
) -> OptimizedDesign:
    """The reported design at z with its verified margins (default: the
    solution's), the history and the termination of the (last) ``solution``."""
    z = solution.z if z is None else z
    margins = solution.margins if margins is None else margins
    history = solution.history
    case = problem.designed_case(z)  # what the compiled functions see
    nominal = problem.nominal(z)
    weight = {k: float(v) for k, v in weight_breakdown(case).items()}
    scaled = dict(zip(problem.constraints, problem.scaled(margins), strict=True))
    violated = tuple(c for c in problem.constraints if margins[c] < 0)
    if robust is not None and robust["verification"]["verdict"] == "not confirmed":
        # The independent Monte Carlo puts the failure probability above P.
        violated = tuple(dict.fromkeys(("failure_probability", *violated)))
    at_bounds = tuple(
        p
        for p, zi in zip(problem.paths, z, strict=True)
        if zi <= 1e-9 or zi >= 1 - 1e-9
    )
    return OptimizedDesign(
        system=system,
        design=problem.design(z),
        bounds={
            p: (float(lo), float(hi))
            for p, lo, hi in zip(
                problem.paths, problem.space.lows, problem.space.highs, strict=True
            )
        },
        weight=weight,
        objective=weight["total"],
        feasible=not violated,
        status=nominal["status"],
        margins=margins,
        min_tension=nominal["min_tension"],
        deployment_time=nominal["deployment_time"],
        reaction_load=float(reaction_load(case)),
        active=tuple(c for c in problem.constraints if 0 <= scaled[c] < _ACTIVE),
        violated=violated,
        at_bounds=at_bounds,
        iterations=len(history),
        history=tuple(history),
        case=set_parameters(problem.original, problem.design(z)),
        robust=robust,
        termination=solution.termination,
        snatch_load=nominal.get("snatch_load"),
        opening_load=nominal.get("opening_load"),
    )
