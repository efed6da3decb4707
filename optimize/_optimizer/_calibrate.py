"""The verification of a robust design by an independent Monte Carlo, and the
calibration of the surrogate's target against it."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._objective import objective
from .._problem import MAX_CORRECTIONS, RobustProblem, confirmable_estimate
from ._solve import Solution, feasible, polish, solve
from ._state import Options


def robust_design(
    problem: RobustProblem, z: np.ndarray, options: Options
) -> tuple[np.ndarray, dict[str, float], dict, Solution]:
    """The robust design from z: solved with the coarse draws (when there are
    fewer than all), then with all of them, then calibrated (`calibrate`)."""
    if problem.coarse_draws < problem.draws:
        # First with a subset of the draws (cheap), then all of them.
        coarse = solve(problem.with_surrogate(draws=problem.coarse_draws), z, options)
        solution = solve(problem, coarse.z, options, coarse.history, coarse.warm)
    else:
        solution = solve(problem, z, options)
    return calibrate(problem, solution, options)


def calibrate(
    problem: RobustProblem, solution: Solution, options: Options
) -> tuple[np.ndarray, dict[str, float], dict, Solution]:
    """Verify a robust design by an independent Monte Carlo and calibrate the
    surrogate's target against it: the chosen design, its margins and its
    ``robust`` record, and the last solve (whose history and termination are
    reported).

    The smoothed probability over the fixed draws is biased (the smoothing) and
    noisy (the draws). Each round verifies the design, then re-optimizes (warm
    started) with the target scaled by (the estimate at which the verification's
    upper 95 % bound would equal P) / (the estimate): up to three corrections,
    stopping at a confirmed design whose estimate is at least half that value. The
    lightest confirmed design is returned, else the last one.
    """
    required = problem.chance.failure_probability
    rounds: list[tuple[float, np.ndarray, dict[str, float], dict[str, Any]]] = []
    z, margins, latest = solution.z, solution.margins, solution
    for round_ in range(MAX_CORRECTIONS + 1):
        verification = problem.verify_by_monte_carlo(z, round_)
        robust: dict[str, Any] = {
            "failure_probability": required,
            "draws": problem.chance.surrogate_draws,
            "seed": problem.chance.seed,
            "smoothing": problem.smoothing,
            "surrogate_target": problem.target,
            "surrogate": problem.target / math.exp(margins["failure_probability"]),
            "corrections": round_,
            "verification": verification,
        }
        rounds.append((float(objective(problem.designed_case(z))), z, margins, robust))
        if not feasible(margins) or round_ == MAX_CORRECTIONS:
            break
        estimate = verification["estimate"]
        # The estimate whose upper 95 % bound is P (> 0: ChanceConstraint checks).
        aim = confirmable_estimate(required, verification["samples"])
        if verification["verdict"] == "confirmed" and estimate >= 0.5 * aim:
            break
        # Scale the target towards that estimate; a design with no failure at all
        # is too safe: double it. (A former rule also doubled it when the interval
        # at the current estimate was wider than P - estimate, which made an
        # unconfirmed design less safe with few verification samples.)
        factor = 0.9 * aim / estimate if estimate > 0 else 2.0
        target = min(problem.target * min(max(factor, 0.1), 3.0), 0.999)
        problem = problem.with_surrogate(target=target)
        z, margins, latest = _retarget(problem, z, margins, latest, options)
    confirmed = [r for r in rounds if r[3]["verification"]["verdict"] == "confirmed"]
    _, z, margins, robust = (
        min(confirmed, key=lambda r: r[0]) if confirmed else rounds[-1]
    )
    return z, margins, robust, latest


def _retarget(
    problem: RobustProblem, z, margins, latest: Solution, options: Options
) -> tuple[np.ndarray, dict[str, float], Solution]:
    """The design for a new surrogate target: Gauss-Newton projection from the
    previous design onto its active constraints at the new target (the new
    optimum when the active set does not change; few evaluations), else a solve
    warm-started from the last one (which it then replaces)."""
    active = np.abs(problem.scaled(margins)) < 1e-4
    if active.any():
        projected = polish(problem, z, active.astype(float))
        new = problem.verify(projected)
        if feasible(new) and np.all(problem.scaled(new)[active] < 1e-4):
            return projected, new, latest
    solution = solve(problem, z, options, latest.history, latest.warm)
    return solution.z, solution.margins, solution
