"""The SQP iteration as a state machine, as optimistix's iterative solvers are:
`init` evaluates the start, `step` solves the step's QP and judges its trial,
`terminate` says whether to stop and why. Everything that changes from step to
step is in the state (`SolverState`); the problem is only evaluated.

Each step (Fletcher's Sl1QP in a trust region; Nocedal and Wright, ch. 18):

1. the QP of the quadratic model of the Lagrangian (the damped BFGS matrix B)
   and the linearized scaled margins, within the bounds and the trust region (a
   box of half-width ``radius``, first ``max_step``), with the linearized
   violations penalized in l1 (`elastic_step`): the plain SQP step wherever the
   linearized margins can be met, the penalty then twice the largest multiplier
   (at least 1); where they cannot, the penalty grows while that meets more;
2. one evaluation at the trial point, judged by the ratio of the l1 merit
   function's fall, f / f_0 + penalty sum(w max(0, -c)), to the model's
   predicted fall: accepted above 1e-4; a trial spoilt by the margins' curvature
   (more violated than linearized, the run ending alike) gets one second-order
   correction first (the least-squares move onto the active margins'
   linearization at the trial point, the remedy of the Maratos effect); the radius
   shrinks to a quarter of the step below a ratio of 0.25, doubles above 0.5 when
   the step reached it;
3. Powell's damped BFGS update of B with the Lagrangian's gradients at both ends
   of the trial (the QP's multipliers), accepted or not: every evaluation has its
   gradient, and a rejected trial still tells the model its curvature.

It converges where the QP's step is below the tolerance with the margins met:
the first-order (KKT) conditions hold there to that tolerance, with the QP's
multipliers. A step below the tolerance with margins unmet, or a radius below it,
is a stationary point of the violation (``stationary``; `_solve` may start again
from a better iterate).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from .._problem import AbstractProblem
from ._qp import StepSolution, elastic_step
from ._record import Recorder
from ._result import Iteration

#: The trust region: a trial is accepted where the merit fell by more than this
#: fraction of the model's prediction; the radius shrinks to a quarter of the step
#: below the second, doubles (to at most the whole box) above the third.
_ACCEPT_ABOVE, _SHRINK_BELOW, _GROW_ABOVE = 1e-4, 0.25, 0.5
_SHRINK, _GROW = 0.25, 2.0
#: The l1 penalty: its growth factor where it is too small to meet the linearized
#: margins, its first value, and where they are met, its ratio to the largest
#: multiplier and its floor.
_PENALTY_FACTOR, _FIRST_PENALTY = 10.0, 10.0
_PENALTY_MARGIN, _MIN_PENALTY = 2.0, 1.0
#: The largest l1 penalty (beyond it an unmet linearization is infeasible).
_MAX_PENALTY = 1e8


@dataclasses.dataclass(frozen=True)
class Options:
    """The optimizer's settings (as `optimize.optimize_design` takes them)."""

    max_iterations: int
    max_step: float
    tolerance: float
    callback: Callable[[Iteration], None] | None


@dataclasses.dataclass(frozen=True, eq=False)
class Warm:
    """What a step hands to the next, and a solve to the next one of the same
    problem (a warm start): the BFGS matrix, the QP's multipliers, the l1 penalty,
    the trust region's radius and how many BFGS updates the matrix has had."""

    hessian: np.ndarray
    multipliers: np.ndarray
    penalty: float
    radius: float
    updates: int = 0


@dataclasses.dataclass(frozen=True, eq=False)
class SolverState:
    """The optimizer between two steps.

    Attributes:
        z: the iterate.
        outputs: the objective, the scaled margins and their Jacobians at z.
        objective_scale: the objective's scale (its value at the start, >= 1).
        warm: the BFGS matrix, multipliers and penalties of the next step.
        evaluations: evaluations of this solve so far.
        history: every iteration so far (of earlier solves too).
        first: where this solve's iterations start in ``history``.
        best_feasible: (objective, z) of the lightest feasible iterate, or None.
        status: the run's status at z (``"full_stretch"``...).
        weights: each margin's weight in the l1 penalty (ones; larger for the
            margins met at the start of a restart from an infeasible point, which
            the restart then keeps).
        termination: why it stopped, once it has (a key of
            `optimize.TERMINATIONS`); None while going on.
    """

    z: np.ndarray
    outputs: tuple
    objective_scale: float
    warm: Warm
    evaluations: int
    history: tuple[Iteration, ...]
    first: int
    best_feasible: tuple[float, np.ndarray] | None
    status: str
    weights: np.ndarray
    termination: str | None = None


def init(
    problem: AbstractProblem,
    z: np.ndarray,
    options: Options,
    history: Sequence[Iteration] = (),
    warm: Warm | None = None,
    weights: np.ndarray | None = None,
) -> SolverState:
    """The state at the start z (evaluated); ``warm``: what a previous solve of
    the problem ended with (its radius reset to ``max_step``), else the identity,
    no multipliers and the first penalties; ``weights``: the margins' weights in
    the penalty (default ones)."""
    record = Recorder(problem, options.callback, history)
    finite, *outputs = record(z)
    if not finite:
        raise ValueError(
            f"the simulation fails at the starting design {problem.design(z)}"
        )
    if warm is None:
        warm = Warm(
            np.eye(len(z)),
            np.zeros(len(problem.constraints)),
            _FIRST_PENALTY,
            options.max_step,
        )
    else:
        # The model carries over; the radius starts afresh (a solve that converged
        # may have ended with a radius below the tolerance).
        warm = dataclasses.replace(warm, radius=options.max_step)
    return SolverState(
        z=np.asarray(z, float),
        outputs=tuple(outputs),
        objective_scale=max(abs(float(outputs[0])), 1.0),
        warm=warm,
        evaluations=record.evaluations,
        history=tuple(record.history),
        first=len(history),
        best_feasible=record.best_feasible,
        status=record.status,
        weights=np.ones(len(problem.constraints)) if weights is None else weights,
    )


def _violation(state: SolverState, margins) -> float:
    """The weighted l1 violation sum(w max(0, -c))."""
    return float(state.weights @ np.maximum(0.0, -np.asarray(margins)))


def _merit(state: SolverState, outputs, penalty: float) -> float:
    """The l1 merit function: f / f_0 + penalty * sum(w max(0, -c))."""
    return float(
        outputs[0] / state.objective_scale + penalty * _violation(state, outputs[1])
    )


def _step_qp(state: SolverState) -> tuple[StepSolution, float]:
    """The step's QP within the trust region, and the l1 penalty of the step."""
    z, warm = state.z, state.warm
    _, g, df, dg = state.outputs
    gradient = df / state.objective_scale
    lower = np.maximum(-warm.radius, -z)
    upper = np.minimum(warm.radius, 1.0 - z)
    penalty, weights = warm.penalty, state.weights
    qp = elastic_step(warm.hessian, gradient, dg, g, lower, upper, penalty * weights)
    if np.any(qp.violations > 0):
        # Steering: a larger penalty where it meets more of the linearized margins.
        while penalty < _MAX_PENALTY:
            larger = min(_PENALTY_FACTOR * penalty, _MAX_PENALTY)
            candidate = elastic_step(
                warm.hessian, gradient, dg, g, lower, upper, larger * weights
            )
            if _violation(state, -candidate.violations) > 0.9 * _violation(
                state, -qp.violations
            ):
                break
            qp, penalty = candidate, larger
        return qp, penalty
    # The linearization is met: a penalty just above the multipliers (a larger one
    # would weigh the margins' curvature over the objective's progress).
    largest = float(np.max(qp.multipliers / weights, initial=0.0))
    return qp, max(_PENALTY_MARGIN * largest, _MIN_PENALTY)


def _new_radius(radius: float, size: float, ratio: float) -> float:
    """The trust region's radius after a trial of length ``size`` whose merit fell
    by ``ratio`` times the model's prediction."""
    if ratio < _SHRINK_BELOW:
        return _SHRINK * size
    if ratio > _GROW_ABOVE and size > 0.99 * radius:
        return min(_GROW * radius, 1.0)
    return radius


def step(problem: AbstractProblem, state: SolverState, options: Options) -> SolverState:
    """One SQP step from the state's iterate (the module docstring)."""
    z, outputs, warm = state.z, state.outputs, state.warm
    g = outputs[1]
    gradient = outputs[2] / state.objective_scale
    qp, penalty = _step_qp(state)
    p = qp.step
    size = float(np.max(np.abs(p), initial=0.0))
    violation = float(np.max(np.maximum(0.0, -g), initial=0.0))
    if size < options.tolerance:
        # At the model's minimum (the box not binding) or out of room.
        met = violation < options.tolerance
        return dataclasses.replace(
            state,
            warm=dataclasses.replace(warm, multipliers=qp.multipliers, penalty=penalty),
            termination="converged" if met else "stationary",
        )
    record = Recorder(
        problem, options.callback, state.history, state.evaluations, state.best_feasible
    )
    trial = np.clip(z + p, 0.0, 1.0)
    finite, *trial_outputs = record(trial)
    trial_status = record.status
    # The model's predicted decrease of the merit, and the actual one.
    predicted = float(
        -(gradient @ p + 0.5 * p @ warm.hessian @ p)
        + penalty * (_violation(state, g) - _violation(state, -qp.violations))
    )
    merit = _merit(state, outputs, penalty)

    def ratio_at(point_outputs) -> float:
        decrease = merit - _merit(state, point_outputs, penalty)
        return decrease / max(predicted, 1e-300)

    ratio = ratio_at(trial_outputs) if finite else -np.inf
    hessian = warm.hessian
    if finite:
        # Every trial teaches the model its curvature, accepted or not.
        hessian = _damped_bfgs(
            hessian,
            p,
            _lagrangian_gradient(state, trial_outputs, qp.multipliers)
            - _lagrangian_gradient(state, outputs, qp.multipliers),
            first=state.warm.updates == 0,
        )
    point, point_outputs, status = trial, trial_outputs, trial_status
    # (A trial whose run ends otherwise, e.g. stalls, met a discontinuity that no
    # correction removes.)
    curved = (
        finite
        and trial_status == state.status
        and _violation(state, trial_outputs[1])
        > _violation(state, -qp.violations) + options.tolerance
    )
    if ratio < _ACCEPT_ABOVE and curved and record.evaluations < options.max_iterations:
        # The margins' curvature spoilt the step (Maratos): a second-order
        # correction before the radius shrinks.
        corrected = _second_order_correction(trial, trial_outputs, qp.multipliers > 0)
        if corrected is not None:
            corrected_finite, *corrected_outputs = record(corrected)
            if corrected_finite and ratio_at(corrected_outputs) >= _ACCEPT_ABOVE:
                point, point_outputs = corrected, corrected_outputs
                status = record.status
                ratio = ratio_at(corrected_outputs)
    base = dataclasses.replace(
        state,
        evaluations=record.evaluations,
        history=tuple(record.history),
        best_feasible=record.best_feasible,
    )
    radius = _new_radius(warm.radius, size, ratio)
    warm = Warm(
        hessian,
        qp.multipliers,
        penalty,
        radius,
        warm.updates + (1 if finite else 0),
    )
    if ratio >= _ACCEPT_ABOVE:
        return dataclasses.replace(
            base, z=point, outputs=tuple(point_outputs), warm=warm, status=status
        )
    if radius < options.tolerance:
        return dataclasses.replace(base, warm=warm, termination="stationary")
    return dataclasses.replace(base, warm=warm)


def _lagrangian_gradient(state: SolverState, outputs, multipliers) -> np.ndarray:
    return outputs[2] / state.objective_scale - outputs[3].T @ multipliers


def _second_order_correction(trial, trial_outputs, active):
    """The least-squares (minimum-norm) move from the trial point onto the
    linearization, at the trial point, of the margins the QP held active
    (``active``); None without any."""
    if not active.any():
        return None
    jacobian = trial_outputs[3][active]
    correction = -np.linalg.pinv(jacobian) @ trial_outputs[1][active]
    return np.clip(trial + correction, 0.0, 1.0)


def _damped_bfgs(hessian, s, y, *, first: bool = False):
    """Powell's damped BFGS update (positive definite for any s != 0); ``first``:
    the identity is first scaled by y'y / s'y (Shanno and Phua)."""
    if not np.any(s):
        return hessian
    sy = float(s @ y)
    if first and sy > 0:
        hessian = float(y @ y) / sy * np.eye(len(s))
    bs = hessian @ s
    sbs = float(s @ bs)
    if sbs <= 0:
        return hessian
    if sy < 0.2 * sbs:
        theta = 0.8 * sbs / (sbs - sy)
        y = theta * y + (1 - theta) * bs
        sy = float(s @ y)
    return hessian - np.outer(bs, bs) / sbs + np.outer(y, y) / sy


def terminate(state: SolverState, options: Options) -> tuple[bool, str | None]:
    """Whether to stop, and why (a key of `optimize.TERMINATIONS`; None while
    going on)."""
    if state.termination is not None:
        return True, state.termination
    if state.evaluations >= options.max_iterations:
        return True, "max_iterations"
    return False, None
