"""The inner problem of the augmented Lagrangian: projected L-BFGS (optax) with
Armijo backtracking within the bounds 0 <= z <= 1."""

from __future__ import annotations

import functools

import jax.numpy as jnp
import numpy as np

from deployjax import stored_jit

from ._lagrangian import AugmentedLagrangian
from ._record import Recorder


@functools.cache
def _lbfgs():
    """optax's L-BFGS preconditioner (the search direction of the inner problems);
    optax is imported when the first design is optimized."""
    import optax

    return optax.scale_by_lbfgs(memory_size=8)


@stored_jit(name="optimize.lbfgs_direction", label="the optimizer's step")
def _lbfgs_direction(gradient, state, z):
    """The L-BFGS preconditioned gradient at z, and the updated memory."""
    return _lbfgs().update(gradient, state, z)


def _backtrack(
    evaluate: Recorder,
    lagrangian: AugmentedLagrangian,
    z,
    value,
    gradient,
    direction,
    limit: int,
):
    """Armijo backtracking from z along ``direction``, within the bounds; each
    shrink goes to the minimum of the quadratic through the value, the slope and the
    trial (within [0.01, 0.5] of the step). The accepted trial, its evaluation, value
    and gradient, or None."""
    step = 1.0
    slope = gradient @ direction
    while step > 1e-10 and evaluate.evaluations < limit:
        trial = np.clip(z + step * direction, 0.0, 1.0)
        ok, *outputs = evaluate(trial)
        shrink = 0.5
        if ok:
            trial_value, trial_gradient = lagrangian(*outputs)
            if trial_value <= value + 1e-4 * gradient @ (trial - z):
                return trial, outputs, trial_value, trial_gradient
            curvature = trial_value - value - slope * step
            if curvature > 0:
                shrink = -slope * step / (2 * curvature)
        step *= min(max(shrink, 0.01), 0.5)
    return None


def inner_solve(
    evaluate: Recorder,
    lagrangian: AugmentedLagrangian,
    z,
    outputs,
    *,
    limit: int,
    max_step: float,
    tolerance: float,
):
    """Minimize the augmented Lagrangian from z by projected L-BFGS (optax) with
    Armijo backtracking, until the projected gradient is below ``tolerance``, a
    step fails or ``limit`` evaluations are spent. The last point and its
    evaluation."""
    value, gradient = lagrangian(*outputs)
    state = _lbfgs().init(jnp.asarray(z))
    for _ in range(limit):
        projected = z - np.clip(z - gradient, 0.0, 1.0)
        if np.max(np.abs(projected)) < tolerance or evaluate.evaluations >= limit:
            break
        direction, new_state = _lbfgs_direction(
            jnp.asarray(gradient), state, jnp.asarray(z)
        )
        direction = -np.asarray(direction)
        if gradient @ direction >= 0:  # not a descent direction: restart
            direction, new_state = -gradient, _lbfgs().init(jnp.asarray(z))
        size = np.max(np.abs(direction))
        if size > max_step:
            direction *= max_step / size
        accepted = _backtrack(
            evaluate, lagrangian, z, value, gradient, direction, limit
        )
        if accepted is None:
            break
        moved = np.max(np.abs(accepted[0] - z))
        z, outputs, value, gradient = accepted
        state = new_state
        if moved < 1e-12:
            break
    return z, outputs
