"""Why the optimizer stops."""

#: Most multiplier updates (the iteration budget usually ends the run first).
MAX_OUTER = 60

#: Why the optimizer stopped (``OptimizedDesign.termination``); the first two are
#: convergence (``OptimizedDesign.converged``), the others ran out of budget.
TERMINATIONS: dict[str, str] = {
    "converged": "the violation and the change of the objective fell below tolerance",
    "stationary": "three successive inner solves made no progress (a stationary "
    "point within the bounds)",
    "max_iterations": "the evaluation budget (max_iterations) ran out",
    "max_outer": f"{MAX_OUTER} multiplier updates did not converge",
}
CONVERGED_TERMINATIONS: tuple[str, ...] = ("converged", "stationary")
