"""One solve of the design problem: the SQP steps until they terminate, then the
polish and the verification of the design (the module docstring of
`optimize._optimizer`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

from .._bracket import illinois
from .._objective import objective
from .._problem import AbstractProblem
from ._result import Iteration
from ._state import Options, SolverState, Warm, init, step, terminate

#: Scaled margin the polish aims at (a hair inside the feasible side).
_POLISH_TARGET = 1e-8
#: Restarts of a solve that ends at a stationary point of the violation, and the
#: weight in the penalty of the margins a restart's infeasible start meets.
_RESTARTS, _KEPT_WEIGHT = 2, 1e3


def feasible(margins: Mapping[str, float]) -> bool:
    return all(m >= 0 for m in margins.values())


@dataclasses.dataclass(frozen=True, eq=False)
class Solution:
    """The end of a solve.

    Attributes:
        z: the design (verified).
        margins: its verified margins.
        history: every iteration so far (of earlier solves too).
        warm: the BFGS matrix, multipliers and penalties the solve ended with (a
            warm start).
        termination: why it stopped (a key of `optimize.TERMINATIONS`).
    """

    z: np.ndarray
    margins: dict[str, float]
    history: tuple[Iteration, ...]
    warm: Warm
    termination: str


def solve(
    problem: AbstractProblem,
    z: np.ndarray,
    options: Options,
    history: Sequence[Iteration] = (),
    warm: Warm | None = None,
) -> Solution:
    """SQP, polish and verification from z, after the iterations ``history``;
    ``warm``: start from what a previous solve of the problem ended with.

    A run that ends at a stationary point of the violation starts again (fresh
    model, first radius) from the best iterate of this solve not yet started
    from, where that one is better than the end: a run that reaches full stretch,
    then the fewest constraints violated, then the least. A point where the
    margins' trade-off has a local minimum (e.g. inside the region of stalled
    runs, where the deployment-time margin worsens as the full-stretch one
    improves) is left for one the search has seen beyond it. On the first restart
    from an infeasible point, the margins it meets weigh a thousand times more in
    the penalty, and where that run ends stationary the next goes on from its end
    with all weighed alike again (a margin met at both ends may be violated in
    between). Twice at most.
    """
    state = init(problem, z, options, history, warm)
    first, tried = state.first, set()
    for restart in range(_RESTARTS + 1):
        while True:
            done, termination = terminate(state, options)
            if done:
                break
            state = step(problem, state, options)
        assert termination is not None
        if termination != "stationary" or restart == _RESTARTS:
            break
        if not np.all(state.weights == 1.0):
            # Stationary for the weighted penalty: on from there, all alike.
            state = _restarted(problem, state, state.z, None, options, first)
            continue
        tried.add(state.z.tobytes())
        start = _restart_point(problem, state, first, tried)
        if start is None:
            break
        z, met = start
        tried.add(z.tobytes())
        # The first restart from an infeasible point keeps the margins it meets
        # (weighed far above the others): the search then reduces the violations
        # it has without trading them for new ones.
        keep = restart == 0 and not met.all()
        weights = np.where(met, _KEPT_WEIGHT, 1.0) if keep else None
        state = _restarted(problem, state, z, weights, options, first)
    assert termination is not None
    if np.all(state.outputs[1] > -options.tolerance):
        z = polish(problem, state.z, state.warm.multipliers)
    else:
        # (An infeasible end, e.g. a stationary point of the violation, has no
        # active set to polish onto.)
        z = state.z
    iterations = state.history[state.first :]
    z, margins = _verified(problem, z, state.best_feasible, iterations)
    return Solution(z, margins, state.history, state.warm, termination)


def _restart_point(problem: AbstractProblem, state: SolverState, first: int, tried):
    """The best iterate of this solve (from ``first``) not yet started from, if it
    is better than the end: a run that reaches full stretch, then the fewest
    constraints violated, then the least. Its z and which margins it meets, or
    None."""

    def badness(status, scaled):
        return (status != "full_stretch", *_badness(scaled))

    def coordinates(item: Iteration) -> np.ndarray:
        return problem.coordinates([item.design[p] for p in problem.paths])

    candidates = [
        item
        for item in state.history[first:]
        if coordinates(item).tobytes() not in tried
    ]
    if not candidates:
        return None
    best = min(
        candidates, key=lambda item: badness(item.status, problem.scaled(item.margins))
    )
    scaled = problem.scaled(best.margins)
    if badness(best.status, scaled) >= badness(state.status, state.outputs[1]):
        return None
    return coordinates(best), scaled >= 0


def _restarted(
    problem: AbstractProblem,
    previous: SolverState,
    z: np.ndarray,
    weights: np.ndarray | None,
    options: Options,
    first: int,
) -> SolverState:
    """A fresh state at z that goes on counting the solve's evaluations, its
    iterations from ``first`` and its lightest feasible iterate."""
    state = init(problem, z, options, previous.history, weights=weights)
    return dataclasses.replace(
        state,
        first=first,
        evaluations=previous.evaluations + state.evaluations,
        best_feasible=previous.best_feasible,
    )


def _badness(scaled: np.ndarray) -> tuple[int, float]:
    """How far scaled margins are from feasible: the number of violated
    constraints, then the sum of the violations."""
    return int(np.sum(scaled < 0)), float(np.sum(np.maximum(0.0, -scaled)))


def _verified(problem: AbstractProblem, z, best_feasible, iterations):
    """The design to report and its verified margins: z if the simulation confirms
    it feasible (or a lighter feasible iterate); else the point nearest z towards
    the best feasible iterate that passes; else (nothing feasible) the iterate that
    violates the fewest constraints, then the least."""
    margins = problem.verify(z)
    if feasible(margins) and best_feasible is not None:
        # Keep the polished design unless a feasible iterate was lighter.
        lightest, z_lightest = best_feasible
        if lightest < float(objective(problem.designed_case(z))) * (1 - 1e-9):
            z, margins = z_lightest, problem.verify(z_lightest)
    if not feasible(margins) and best_feasible is not None:
        z = _bisect_to_feasible(problem, z, best_feasible[1])
        margins = problem.verify(z)
    elif not feasible(margins):
        # Infeasible within the bounds: report the iterate that violates the fewest
        # constraints (then the least), which says which constraints conflict.
        def badness(item: Iteration):
            return _badness(problem.scaled(item.margins))

        closest = min(iterations, key=badness)
        if badness(closest) < _badness(problem.scaled(margins)):
            z = problem.coordinates([closest.design[p] for p in problem.paths])
            margins = problem.verify(z)
    return z, margins


def polish(
    problem: AbstractProblem, z: np.ndarray, multipliers: np.ndarray
) -> np.ndarray:
    """Gauss-Newton projection of z onto the active constraints."""
    f, g, _, dg, _ = problem.evaluate(z)
    scaled = g / problem.scales
    active = (multipliers > 0) | (np.abs(scaled) < 1e-2)
    if not active.any():
        return z
    for _ in range(8):
        residual = scaled[active] - _POLISH_TARGET
        if np.all(np.abs(residual) < 1e-10):
            break
        free = (z > 1e-12) & (z < 1 - 1e-12)
        if not free.any():
            free = np.ones_like(z, bool)
        jacobian = (dg / problem.scales[:, None])[active][:, free]
        step = -np.linalg.pinv(jacobian) @ residual
        candidate = np.array(z)
        candidate[free] = np.clip(z[free] + step, 0.0, 1.0)
        f_new, g_new, _, dg_new, _ = problem.evaluate(candidate)
        if not np.all(np.isfinite([f_new, *g_new])):
            break
        z, g, dg = candidate, g_new, dg_new
        scaled = g / problem.scales
    return z


def _bisect_to_feasible(
    problem: AbstractProblem, z: np.ndarray, feasible_end: np.ndarray
) -> np.ndarray:
    """The point nearest z on the segment z -> feasible_end that passes the
    verification: bracketing root finding (Illinois) on the smallest scaled margin
    along the segment, ended at a feasible point within 1e-6 of the boundary."""

    def worst(t):
        margins = problem.verify(z + t * (feasible_end - z))
        return min(
            margins[c] / s
            for c, s in zip(problem.constraints, problem.scales, strict=True)
        )

    f_low, f_high = worst(0.0), worst(1.0)  # 1: the feasible end
    if f_low >= 0 or f_high < 0:
        return z if f_low >= 0 else feasible_end
    _, high = illinois(
        worst, 0.0, 1.0, f_low, f_high, xtol=1e-9, ftol=1e-6, iterations=40
    )
    return z + high * (feasible_end - z)
