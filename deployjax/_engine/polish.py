"""The polish of the tension minimum: a Newton step on dT_V/dt = 0 from the tracker's estimate, by a Runge-Kutta step of the exact dynamics from the nearest saved state."""

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp

from .._model.dynamics import (
    tension_curvature,
    vector_field,
)

if TYPE_CHECKING:
    from .tracking import TensionMinimum


def _runge_kutta(state, t0, t1, args, substeps: int = 4):
    """Classical fourth-order Runge-Kutta from t0 to t1 in ``substeps`` equal steps.

    Used inside one accepted solver step (to reach the time of a tension minimum),
    where the local error ``(t1 - t0)^5 / substeps^4`` is far below the solver's.
    One loop over the stages, so that a compiled program holds one copy of the
    vector field, not four; the arithmetic is that of the textbook form, operation
    for operation.
    """
    step = (t1 - t0) / substeps
    nodes = jnp.array([0.0, 0.5, 0.5, 1.0])  # stage times, in steps
    weights = jnp.array([1.0, 2.0, 2.0, 1.0])  # (k1 + 2 k2 + 2 k3 + k4) / 6

    def stage(j, carry):
        y, k, total = carry
        i = j % 4
        offset = nodes[i] * step
        k = vector_field(
            t0 + (j // 4) * step + offset, jnp.where(i == 0, y, y + offset * k), args
        )
        total = jnp.where(i == 0, k, total + weights[i] * k)
        y = jnp.where(i == 3, y + step / 6 * total, y)
        return y, k, total

    zeros = jnp.zeros_like(state)
    return jax.lax.fori_loop(0, 4 * substeps, stage, (state, zeros, zeros))[0]


def _refine_minimum(args, minimum: "TensionMinimum"):
    """Polish an interior minimum of T_V found by the tracker (`deployjax._engine.tracking`).

    The cubic's estimate t* of the minimum's time is kept fixed (no gradient flows
    through it: at a minimum dT_V/dt = 0, the envelope theorem), the state is
    integrated from the start of the step holding it to t* (`_runge_kutta`),
    and one Newton step on dT_V/dt = 0 gives ``T - T'^2 / (2 T'')``: the minimum to
    third order in the error of t*, with the exact envelope-theorem derivative.
    """
    interior = minimum.interior
    value, time = minimum.value, minimum.time
    safe_start = jnp.where(interior, minimum.step_time, 0.0)
    t_star = jnp.where(interior, jax.lax.stop_gradient(time), safe_start)
    t_star = jnp.maximum(t_star, safe_start)
    y_start = jnp.where(
        interior, minimum.step_state, jnp.zeros_like(minimum.step_state)
    )
    state = _runge_kutta(y_start, safe_start, t_star, args)
    tension, rate, curvature = tension_curvature(t_star, state, *args)
    convex = interior & (curvature > 0)
    safe_curvature = jnp.where(convex, curvature, 1.0)
    polished = tension - rate**2 / (2.0 * safe_curvature)
    polished_time = t_star - rate / safe_curvature
    ok = convex & jnp.isfinite(polished) & (polished <= value + jnp.abs(value) * 1e-3)
    return jnp.where(ok, polished, value), jnp.where(ok, polished_time, time)
