"""The quadratic programs of the SQP steps: a dense convex QP by the dual
active-set method of Goldfarb and Idnani (Math. Programming 27, 1983), and the
elastic (l1-penalty) step problem built on it.

The problems have a few design variables and a few constraints (a dozen rows
with the bounds), so the method recomputes its small projections at every
change of the active set instead of updating factorizations. Host NumPy: the
step is computed between two simulations, not inside the compiled programs.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class QPSolution:
    """x, the multipliers of the constraints (>= 0, zero for inactive ones) and
    whether the constraints are consistent (False: no x meets them all)."""

    x: np.ndarray
    multipliers: np.ndarray
    feasible: bool


def solve_qp(
    hessian: np.ndarray,
    gradient: np.ndarray,
    normals: np.ndarray,
    rhs: np.ndarray,
    *,
    initial_active: np.ndarray | None = None,
    tolerance: float = 1e-12,
) -> QPSolution:
    """min 1/2 x'Hx + g'x subject to N x >= b (H symmetric positive definite).

    Goldfarb-Idnani: from the minimum over the initial working set (default none:
    the unconstrained minimum), add the most violated constraint, dropping the
    active ones whose multiplier would turn negative, until none is violated by
    more than ``tolerance`` (relative to its normal's norm and b). The working set's
    normals stay linearly independent. ``initial_active``: rows taken as active at
    the start; the caller guarantees that their multipliers at that point are >= 0
    (e.g. bounds at which the linear term pushes outwards).
    """
    hessian = np.asarray(hessian, float)
    gradient = np.asarray(gradient, float)
    normals = np.atleast_2d(np.asarray(normals, float))
    rhs = np.asarray(rhs, float)
    n, m = len(gradient), len(rhs)
    inverse = np.linalg.inv(0.5 * (hessian + hessian.T))
    row_norms = np.maximum(np.linalg.norm(normals, axis=1), 1e-300)
    slack_tolerance = tolerance * (1.0 + np.abs(rhs))
    multipliers = np.zeros(m)
    active: list[int] = []
    if initial_active is not None and len(initial_active):
        active = [int(i) for i in initial_active]
        x, multipliers[active] = _working_set_minimum(
            inverse, gradient, normals[active], rhs[active]
        )
    else:
        x = -inverse @ gradient
    for _ in range(10 * (m + n) + 20):
        slack = normals @ x - rhs
        scaled = slack / row_norms
        scaled[active] = np.inf
        worst = int(np.argmin(scaled)) if m else 0
        if m == 0 or slack[worst] >= -slack_tolerance[worst]:
            return QPSolution(x, multipliers, True)
        added = normals[worst]
        while True:
            # The primal direction (in the null space of the active normals, in the
            # H-metric) and the change of the active multipliers per unit step.
            if active:
                working = normals[active]
                projected = working @ inverse
                dual = np.linalg.solve(projected @ working.T, projected @ added)
                direction = inverse @ added - inverse @ working.T @ dual
            else:
                dual = np.zeros(0)
                direction = inverse @ added
            # Partial step: the first active multiplier to reach zero.
            partial, drop = np.inf, -1
            for k, j in enumerate(active):
                if dual[k] > 1e-14 * (1.0 + abs(multipliers[j])):
                    ratio = multipliers[j] / dual[k]
                    if ratio < partial:
                        partial, drop = ratio, k
            curvature = float(direction @ added)
            slack_worst = float(added @ x - rhs[worst])
            dependent = curvature <= 1e-14 * float(added @ inverse @ added)
            full = np.inf if dependent else -slack_worst / curvature
            step = min(partial, full)
            if not np.isfinite(step):
                return QPSolution(x, multipliers, False)
            if not dependent:
                x = x + step * direction
            for k, j in enumerate(active):
                multipliers[j] -= step * dual[k]
            multipliers[worst] += step
            if step == full:
                active.append(worst)
                break
            # Drop the constraint whose multiplier reached zero, and go on adding.
            multipliers[active[drop]] = 0.0
            del active[drop]
    # (The method ends in finitely many changes of the active set; this bound only
    # guards against rounding cycles. Say whether the point met the constraints.)
    slack = normals @ x - rhs
    return QPSolution(x, multipliers, bool(np.all(slack >= -slack_tolerance)))


def _working_set_minimum(inverse, gradient, working, values):
    """The minimum of the QP with the working set's rows as equalities, and their
    multipliers."""
    projected = working @ inverse
    multipliers = np.linalg.solve(projected @ working.T, values + projected @ gradient)
    return inverse @ (working.T @ multipliers - gradient), multipliers


@dataclasses.dataclass(frozen=True)
class StepSolution:
    """The SQP step p, the multipliers of the constraints (one per margin) and the
    linearized violations t >= 0 the penalty did not remove (all zero where the
    linearized constraints are met)."""

    step: np.ndarray
    multipliers: np.ndarray
    violations: np.ndarray


def elastic_step(
    hessian: np.ndarray,
    gradient: np.ndarray,
    jacobian: np.ndarray,
    margins: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    penalty: float | np.ndarray,
) -> StepSolution:
    """The step of Fletcher's Sl1QP: min over lower <= p <= upper of
    1/2 p'Bp + g'p + sum(penalty * max(0, -(c + J p))) (``penalty``: one for every
    margin, or one per margin).

    As a QP in (p, t): the constraints c + Jp + t >= 0, t >= 0, with the bounds on
    p; t enters the objective linearly (and with a tiny curvature that keeps the
    QP strictly convex). Where the linearized constraints can be met, the step is
    the plain SQP step (t = 0: the step of every penalty above its multipliers, which
    the caller then chooses): that QP is solved first, and exactly; only where it is
    infeasible is the elastic one solved (from every t at zero, t >= 0 active with
    multipliers equal to the penalty). ``lower < 0 < upper``.
    """
    n, m = len(gradient), len(margins)
    bounds = np.vstack([np.eye(n), -np.eye(n)])
    plain = solve_qp(
        hessian,
        gradient,
        np.vstack([jacobian, bounds]),
        np.concatenate([-margins, lower, -upper]),
    )
    if plain.feasible:
        step = np.clip(plain.x, lower, upper)
        return StepSolution(step, plain.multipliers[:m], np.zeros(m))
    scale = max(float(np.max(np.abs(np.diag(hessian)))), 1e-12)
    big = np.zeros((n + m, n + m))
    big[:n, :n] = hessian
    big[n:, n:] = 1e-6 * scale * np.eye(m)
    linear = np.concatenate([gradient, np.broadcast_to(penalty, (m,))])
    eye_n, eye_m, zeros = np.eye(n), np.eye(m), np.zeros
    normals = np.vstack(
        [
            np.hstack([jacobian, eye_m]),  # c + J p + t >= 0
            np.hstack([zeros((m, n)), eye_m]),  # t >= 0
            np.hstack([eye_n, zeros((n, m))]),  # p >= lower
            np.hstack([-eye_n, zeros((n, m))]),  # p <= upper
        ]
    )
    rhs = np.concatenate([-margins, np.zeros(m), lower, -upper])
    solution = solve_qp(big, linear, normals, rhs, initial_active=np.arange(m, 2 * m))
    step = np.clip(solution.x[:n], lower, upper)
    violations = np.maximum(0.0, -(margins + jacobian @ step))
    return StepSolution(step, solution.multipliers[:m], violations)
