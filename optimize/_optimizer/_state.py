"""The outer iteration of the augmented Lagrangian as a state machine, as
optimistix's iterative solvers are: `init` evaluates the start, `step` runs one
inner solve and updates the multipliers, `terminate` says whether to stop and why.
Everything that changes from step to step is in the state (`SolverState`); the
problem is only evaluated."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np

from .._problem import AbstractProblem
from ._inner import inner_solve
from ._lagrangian import AugmentedLagrangian
from ._record import Recorder
from ._result import Iteration
from ._terminations import MAX_OUTER


@dataclasses.dataclass(frozen=True)
class Options:
    """The optimizer's settings (as `optimize.optimize_design` takes them)."""

    max_iterations: int
    max_step: float
    tolerance: float
    callback: Callable[[Iteration], None] | None


@dataclasses.dataclass(frozen=True, eq=False)
class SolverState:
    """The optimizer between two steps.

    Attributes:
        z: the iterate.
        outputs: the objective, the scaled margins and their Jacobians at z.
        lagrangian: the augmented Lagrangian (multipliers and penalty) of the next
            inner solve.
        evaluations: evaluations of this solve so far.
        history: every iteration so far (of earlier solves too).
        first: where this solve's iterations start in ``history``.
        best_feasible: (objective, z) of the lightest feasible iterate, or None.
        steps: inner solves (multiplier updates) done.
        still: consecutive inner solves that did not move.
        last_violation, last_objective: those at the end of the previous step.
        converged: whether the last step met the tolerances.
    """

    z: np.ndarray
    outputs: tuple
    lagrangian: AugmentedLagrangian
    evaluations: int
    history: tuple[Iteration, ...]
    first: int
    best_feasible: tuple[float, np.ndarray] | None
    steps: int = 0
    still: int = 0
    last_violation: float = math.inf
    last_objective: float = math.inf
    converged: bool = False


def init(
    problem: AbstractProblem,
    z: np.ndarray,
    options: Options,
    history: Sequence[Iteration] = (),
    warm: AugmentedLagrangian | None = None,
) -> SolverState:
    """The state at the start z (evaluated); ``warm``: the multipliers and penalty
    a previous solve ended with, else none and 10."""
    record = Recorder(problem, options.callback, history)
    finite, *outputs = record(z)
    if not finite:
        raise ValueError(
            f"the simulation fails at the starting design {problem.design(z)}"
        )
    scale = max(abs(float(outputs[0])), 1.0)
    if warm is None:
        lagrangian = AugmentedLagrangian(
            scale, np.zeros(len(problem.constraints)), 10.0
        )
    else:
        lagrangian = AugmentedLagrangian(scale, warm.multipliers, warm.penalty)
    return SolverState(
        z=z,
        outputs=tuple(outputs),
        lagrangian=lagrangian,
        evaluations=record.evaluations,
        history=tuple(record.history),
        first=len(history),
        best_feasible=record.best_feasible,
    )


def step(problem: AbstractProblem, state: SolverState, options: Options) -> SolverState:
    """One inner solve from the state's iterate, then the multiplier update (and a
    larger penalty when the violation did not shrink enough)."""
    record = Recorder(
        problem,
        options.callback,
        state.history,
        state.evaluations,
        state.best_feasible,
    )
    z, outputs = inner_solve(
        record,
        state.lagrangian,
        state.z,
        state.outputs,
        limit=options.max_iterations,
        max_step=options.max_step,
        tolerance=options.tolerance,
    )
    f, g = outputs[0], outputs[1]
    violation = float(np.max(np.maximum(0.0, -g), initial=0.0))
    lagrangian = state.lagrangian.updated(g)
    converged = bool(
        violation < options.tolerance
        and abs(f - state.last_objective)
        < options.tolerance * lagrangian.objective_scale
    )
    if not converged and violation > 0.25 * state.last_violation:
        lagrangian = lagrangian.grown()
    return dataclasses.replace(
        state,
        z=z,
        outputs=tuple(outputs),
        lagrangian=lagrangian,
        evaluations=record.evaluations,
        history=tuple(record.history),
        best_feasible=record.best_feasible,
        steps=state.steps + 1,
        still=state.still + 1 if np.array_equal(z, state.z) else 0,
        last_violation=violation,
        last_objective=float(f),
        converged=converged,
    )


def terminate(state: SolverState, options: Options) -> tuple[bool, str | None]:
    """Whether to stop, and why (a key of `optimize.TERMINATIONS`; None while
    going on)."""
    if state.converged:
        return True, "converged"
    if state.steps >= MAX_OUTER:
        return True, "max_outer"
    if state.evaluations >= options.max_iterations:
        return True, "max_iterations"
    if state.still >= 3:
        return True, "stationary"
    return False, None
