"""The running minimum of the line tension T_V (eq. 4) over a diffrax solve.

The minimum is tracked inside the solver's loop, in the solver state, instead of from
the points saved at every step (``SaveAt(steps=True)``). Saved steps need a buffer of
``max_steps`` points per lane, and under ``jax.vmap`` every iteration of the loop
selects over the whole buffer of every lane, so a batch's cost followed
``max_steps``. The tracker carries a few scalars.

What it computes is the same as the minimum over the saved points: the smallest of
T_V at every accepted step's end and of the minimum of the cubic Hermite interpolant
(values and time derivatives at both ends) inside each step where dT_V/dt changes
sign from negative to positive. A step is only *settled* into the running minimum when
the solver takes the next one: the last accepted step may reach past an event (the
section's end, a stall), and diffrax ends the solve there by interpolation, so its
interval is closed afterwards with the state at the event (`close`).
"""

from collections.abc import Callable

import diffrax
import equinox as eqx
import jax.numpy as jnp

from .._model.dynamics import tension_and_rate
from .._types import Array, Bool, Float
from .hermite import hermite_coefficients

__all__ = [
    "TensionMinimum",
    "TrackingSolver",
    "close",
    "interval_minimum",
    "tracking_solver",
]


def interval_minimum(
    start_time, end_time, start_value, end_value, start_slope, end_slope
):
    """The interior minimum of the cubic Hermite interpolant on [start, end].

    Values and slopes (time derivatives) at both ends define the cubic; where the slope
    changes from negative to positive inside the interval, its minimum is returned
    (fourth-order accurate in the step size; its derivative with respect to the end
    values is the envelope-theorem derivative of the true minimum). Returns
    ``(value, time, found)``; ``value`` is ``inf`` where no interior minimum exists.
    Works elementwise on arrays. Masked arithmetic uses safe values first ("double
    where"), so gradients stay finite.
    """
    pair = end_time - start_time > 0
    step = jnp.where(pair, end_time - start_time, 1.0)
    v0 = jnp.where(pair, start_value, 0.0)
    v1 = jnp.where(pair, end_value, 0.0)
    d0 = jnp.where(pair, start_slope, 0.0) * step
    d1 = jnp.where(pair, end_slope, 0.0) * step
    interior = pair & (d0 < 0) & (d1 > 0)
    # p(s) = a s^3 + b s^2 + c s + v0 on s in [0, 1] (deployjax._engine.hermite).
    a, b, c = hermite_coefficients(v0, d0, v1, d1)
    disc = b**2 - 3.0 * a * c
    ok = interior & (disc > 0)
    root = jnp.sqrt(jnp.where(ok, disc, 1.0))
    denominator = b + root
    ok = ok & (denominator > 0)
    # The root of p'(s) = 3 a s^2 + 2 b s + c at which p'' > 0, rationalised so that
    # it also holds when a -> 0.
    s = jnp.clip(-c / jnp.where(ok, denominator, 1.0), 0.0, 1.0)
    cubic_value = ((a * s + b) * s + c) * s + v0
    value = jnp.where(ok, cubic_value, jnp.inf)
    time = jnp.where(ok, jnp.where(pair, start_time, 0.0) + s * step, 0.0)
    return value, time, ok


class TensionMinimum(eqx.Module):
    """The smallest T_V found so far (N) and where; with several tracked quantities
    (``tension`` returning arrays), each field has their leading shape.

    Attributes:
        value: the minimum (N); ``inf`` before any point.
        time: when it occurs (s).
        interior: whether it is an interior minimum of a step's cubic (then
            ``step_time`` and ``step_state`` are that step's start, from which
            the minimum is polished) rather than a step point.
        step_time, step_state: start of the step holding an interior minimum.
    """

    value: Float[Array, "*tracked"]
    time: Float[Array, "*tracked"]
    interior: Bool[Array, "*tracked"]
    step_time: Float[Array, "*tracked"]
    step_state: Float[Array, "*tracked 4"]

    def update(self, value, time, interior, step_time, step_state) -> "TensionMinimum":
        """This minimum or the candidate, whichever is smaller (the earlier on ties),
        elementwise where several quantities are tracked."""
        better = value < self.value
        pick = lambda new, old: jnp.where(better, new, old)  # noqa: E731
        state_better = jnp.reshape(better, jnp.shape(better) + (1,))
        return TensionMinimum(
            value=pick(value, self.value),
            time=pick(time, self.time),
            interior=pick(interior, self.interior),
            step_time=pick(step_time, self.step_time),
            step_state=jnp.where(state_better, step_state, self.step_state),
        )

    def with_interval(self, t0, y0, tension0, slope0, t1, tension1, slope1):
        """Settle the step from (t0, y0) to t1: its interior minimum, then its end."""
        value, time, found = interval_minimum(
            t0, t1, tension0, tension1, slope0, slope1
        )
        out = self.update(value, time, found, t0, y0)
        return out.update(tension1, t1, jnp.asarray(False), t0, y0)


class _TrackerState(eqx.Module):
    minimum: TensionMinimum  # over t0 and every settled step
    # The last accepted step: its start (time, state, T_V, dT_V/dt) and its end's
    # T_V and dT_V/dt (its end time and state are the next step's t0 and y0).
    start_time: Float[Array, ""]
    start_state: Float[Array, "4"]
    start_tension: Float[Array, "*tracked"]
    start_slope: Float[Array, "*tracked"]
    end_tension: Float[Array, "*tracked"]
    end_slope: Float[Array, "*tracked"]


class TrackingSolver(diffrax.AbstractAdaptiveSolver, diffrax.AbstractWrappedSolver):
    """A diffrax solver that wraps another and tracks the minimum of T_V.

    ``tension(t, y, args)`` gives T_V and dT_V/dt from the solve's ``args`` (or
    arrays of several quantities and their rates, each tracked); by default
    ``args`` are ``(case, segment, dynamics)``, the arguments of
    `tension_and_rate`. Read the result with ``SaveAt(solver_state=True)`` and
    `close`.
    """

    # (mypy reads diffrax's eqx.AbstractVar `solver` as a class variable, and its
    # eqx.AbstractClassVar `interpolation_cls` as one a property cannot implement.)
    solver: diffrax.AbstractSolver  # type: ignore[misc]
    tension: Callable | None = eqx.field(static=True, default=None)

    @property
    def term_structure(self):
        return self.solver.term_structure

    @property
    def interpolation_cls(self):  # type: ignore[override]  # pyright: ignore
        return self.solver.interpolation_cls

    @property
    def term_compatible_contr_kwargs(self):
        return self.solver.term_compatible_contr_kwargs

    @property
    def scan_kind(self):
        # diffrax's adjoints treat a wrapped Runge-Kutta solver as one and read its
        # scan_kind (ForwardMode and DirectAdjoint replace None by their own kind,
        # which cannot be done through this property: pass the inner solver with
        # the kind already set, see ``tracking_solver``).
        return self.solver.scan_kind  # type: ignore[attr-defined]

    def order(self, terms):
        return self.solver.order(terms)

    def strong_order(self, terms):
        return self.solver.strong_order(terms)

    def error_order(self, terms):
        return self.solver.error_order(terms)

    def _tension(self, t, y, args):
        if self.tension is None:
            return tension_and_rate(t, y, *args)
        return self.tension(t, y, args)

    def init(self, terms, t0, t1, y0, args):
        tension, slope = self._tension(t0, y0, args)
        t0 = jnp.asarray(t0, dtype=jnp.result_type(tension))
        shape = jnp.shape(tension)
        times = jnp.broadcast_to(t0, shape)
        states = jnp.broadcast_to(y0, shape + jnp.shape(y0))
        no = jnp.zeros(shape, dtype=bool)
        nothing = TensionMinimum(
            value=jnp.full_like(tension, jnp.inf),
            time=times,
            interior=no,
            step_time=times,
            step_state=states,
        )
        tracker = _TrackerState(
            minimum=nothing.update(tension, times, no, times, states),
            start_time=t0,
            start_state=y0,
            start_tension=tension,
            start_slope=slope,
            end_tension=tension,
            end_slope=slope,
        )
        return self.solver.init(terms, t0, t1, y0, args), tracker

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        inner, tracker = solver_state
        y1, y_error, dense_info, inner, result = self.solver.step(
            terms, t0, t1, y0, args, inner, made_jump
        )
        tension1, slope1 = self._tension(t1, y1, args)
        # The previous step is inside the solve (the solver went on from it).
        minimum = tracker.minimum.with_interval(
            tracker.start_time,
            tracker.start_state,
            tracker.start_tension,
            tracker.start_slope,
            t0,
            tracker.end_tension,
            tracker.end_slope,
        )
        tracker = _TrackerState(
            minimum=minimum,
            start_time=jnp.asarray(t0, dtype=tracker.start_time.dtype),
            start_state=y0,
            start_tension=tracker.end_tension,
            start_slope=tracker.end_slope,
            end_tension=tension1,
            end_slope=slope1,
        )
        return y1, y_error, dense_info, (inner, tracker), result

    def func(self, terms, t0, y0, args):
        return self.solver.func(terms, t0, y0, args)


def tsit5_for(adjoint: diffrax.AbstractAdjoint) -> diffrax.Tsit5:
    """Tsit5 with the stage loop's kind set as diffrax sets it for a bare Tsit5
    under ``adjoint`` ("lax" for forward mode, "bounded" for DirectAdjoint, the
    default "checkpointed" otherwise)."""
    if isinstance(adjoint, diffrax.ForwardMode):
        return diffrax.Tsit5(scan_kind="lax")
    if isinstance(adjoint, diffrax.DirectAdjoint):
        return diffrax.Tsit5(scan_kind="bounded")
    return diffrax.Tsit5()


def tracking_solver(
    adjoint: diffrax.AbstractAdjoint, tension: Callable | None = None
) -> TrackingSolver:
    """`tsit5_for` ``adjoint``, wrapped in a `TrackingSolver` of ``tension``."""
    return TrackingSolver(tsit5_for(adjoint), tension)


def close(solver_state, final_time, final_tension, final_slope) -> TensionMinimum:
    """The minimum over the whole solve, from the final ``solver_state`` of a
    `TrackingSolver` and T_V, dT_V/dt at the solve's end (which may lie inside
    the last step, at an event)."""
    _, tracker = solver_state
    return tracker.minimum.with_interval(
        tracker.start_time,
        tracker.start_state,
        tracker.start_tension,
        tracker.start_slope,
        final_time,
        final_tension,
        final_slope,
    )
