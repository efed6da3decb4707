"""Why the optimizer stops."""

#: Why the optimizer stopped (``OptimizedDesign.termination``); the first two are
#: convergence (``OptimizedDesign.converged``), the last ran out of budget.
TERMINATIONS: dict[str, str] = {
    "converged": "the step fell below tolerance with every constraint met (the "
    "first-order optimality conditions hold)",
    "stationary": "the step fell below tolerance with constraints unmet, or no step "
    "along the quadratic model decreased the merit: a stationary point of the "
    "violation within the bounds (the constraints cannot be met from there)",
    "max_iterations": "the evaluation budget (max_iterations) ran out",
}
CONVERGED_TERMINATIONS: tuple[str, ...] = ("converged", "stationary")
