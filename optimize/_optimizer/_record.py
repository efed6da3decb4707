"""The evaluations of the scaled problem during a step of the optimizer."""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

from .._problem import AbstractProblem
from ._result import Iteration


class Recorder:
    """Evaluations of the scaled problem at normalised designs ``z``, each recorded
    as an `Iteration` (and passed to the callback) and counted, keeping the lightest
    feasible iterate. A step of the optimizer starts one from its state's record and
    puts what it recorded into the next state.

    Attributes:
        history: every iteration so far (of earlier solves too).
        evaluations: evaluations of this solve (its budget is ``max_iterations``).
        best_feasible: (objective, z) of the lightest feasible iterate of this
            solve, or None.
        status: the run's status (a name of `deployjax.STATUS_NAMES`) at the last
            evaluation.
    """

    def __init__(
        self,
        problem: AbstractProblem,
        callback: Callable[[Iteration], None] | None,
        history: Iterable[Iteration],
        evaluations: int = 0,
        best_feasible: tuple[float, np.ndarray] | None = None,
    ):
        self.problem, self.callback = problem, callback
        self.history = list(history)
        self.evaluations = evaluations
        self.best_feasible = best_feasible
        self.status = ""

    def __call__(self, z):
        """Whether everything is finite, and the objective, the scaled margins and
        their Jacobians at z."""
        problem, history = self.problem, self.history
        self.evaluations += 1
        f, g, df, dg, status = problem.evaluate(z)
        self.status = status
        scales = problem.scales
        finite = np.isfinite([f, *g]).all() and np.isfinite(df).all()
        finite = finite and np.isfinite(dg).all()
        if finite:
            margins = dict(zip(problem.constraints, map(float, g), strict=True))
            violation = float(np.max(np.maximum(0.0, -g / scales), initial=0.0))
            item = Iteration(
                len(history), problem.design(z), float(f), margins, violation, status
            )
            history.append(item)
            if self.callback is not None:
                self.callback(item)
            best = self.best_feasible
            if violation == 0.0 and (best is None or f < best[0]):
                self.best_feasible = (float(f), np.array(z))
        return finite, f, g / scales, df, dg / scales[:, None]
