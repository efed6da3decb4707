"""The deployment simulation: eqs. (1)-(2) integrated with diffrax up to full stretch,
stall or the time limit.

The run is integrated piecewise, one segment per section and, for a rocket, one more
at burnout. Each segment ends at an event located by root finding (the section's end,
or the deployment rate reaching zero) or, for burnout and the time limit, at its
final time. The right-hand side is therefore smooth inside every segment, and the
times of section ends and of burnout are differentiable: gradients with respect to a
section's length or the rocket's total impulse are exact, not smeared.
"""

import dataclasses
import functools
from typing import TYPE_CHECKING, TypedDict

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._model.case import Case
from .._model.dynamics import (
    AbstractDynamics,
    FlightDynamics,
    mouth_tension,
    segment_at,
    tension_and_rate,
    tension_curvature,
    vector_field,
)
from .._model.snatch import (
    Hold,
    arrested_mass,
    picked_up,
    release_load,
    snatch_forces,
    snatch_vector_field,
    starting_hold,
)
from .._runtime.checks import checks_as_nan
from .._runtime.store import StoredFunction
from .._types import Array, Float, FloatScalar, IntScalar
from .hermite import hermite
from .status import Status

if TYPE_CHECKING:
    import diffrax

    from .tracking import TensionMinimum

#: The default dynamics: deployment in flight, eqs. (1)-(2).
FLIGHT = FlightDynamics()


@functools.cache
def _adjoints() -> dict:
    import diffrax

    return {
        #: The default adjoint: reverse-mode differentiation (``jax.grad``).
        "REVERSE_MODE": diffrax.RecursiveCheckpointAdjoint(),
        #: Forward-mode differentiation (``jax.jvp``, ``jax.jacfwd``, fits).
        "FORWARD_MODE": diffrax.ForwardMode(),
    }


def __getattr__(name: str):
    # FORWARD_MODE and REVERSE_MODE (diffrax adjoints) are made when first asked
    # for: importing diffrax (0.2 s) is left to the processes that trace.
    if name in ("FORWARD_MODE", "REVERSE_MODE"):
        return _adjoints()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: The names of `DeploymentResult.snatch_event`'s codes: where the snatch load occurs.
SNATCH_EVENTS: tuple[str, ...] = ("line_stretch", "full_stretch")


class Series(eqx.Module):
    """Time histories saved at every accepted solver step, segment by segment.

    Arrays have a leading axis of segments and a second axis of saved points; unused
    points hold ``inf`` in ``time`` and ``valid`` is False there. Use
    [`DeploymentResult.history`][deployjax.DeploymentResult.history] to get them as flat
    NumPy arrays.

    Attributes:
        time: s. state: ``(x, rate, vehicle_velocity, altitude)``.
        tension: T_V, eq. (4) (N). valid: which points are real.
        state_rate, tension_rate: time derivatives of state and tension, for
            interpolation between the saved points.
        bag_tension, bag_tension_rate: with elastic lines (``[snatch]``), the
            line tension at the bag (`Forces.bag_tension`) and its time derivative
            (N, N/s); None otherwise.
    """

    time: Float[Array, "segments points"]
    state: Float[Array, "segments points 4"]
    tension: Float[Array, "segments points"]
    valid: Array
    state_rate: Float[Array, "segments points 4"]
    tension_rate: Float[Array, "segments points"]
    bag_tension: Float[Array, "segments points"] | None = None
    bag_tension_rate: Float[Array, "segments points"] | None = None


class Samples(eqx.Module):
    """The state at requested times (``simulate_case(..., sample_times=...)``).

    Attributes:
        time: the requested times (s).
        state: ``(x, rate, vehicle_velocity, altitude)`` at each time; after the end
            of the run, the state at the end.
        valid: whether each time fell inside the run.
    """

    time: Float[Array, " samples"]
    state: Float[Array, "samples 4"]
    valid: Array


class DeploymentResult(eqx.Module):
    """The outcome of one deployment run (or, under vmap, of a batch).

    Attributes:
        status: how the run ended ([`Status`][deployjax.Status]).
        deployment_time: time of full stretch, stall or time limit (s).
        deployed_length: x at the end (m).
        rate_at_end: deployment rate at the end (m/s).
        vehicle_velocity_at_end: vehicle speed at the end (m/s).
        altitude_at_end: altitude at the end (m).
        min_tension: minimum of T_V (eq. 4) from t = 0 to the end, on both sides of
            every section jump (N).
        min_tension_time: when that minimum occurs (s).
        final_section: index of the section at the bag mouth at the end.
        num_steps: accepted solver steps over all segments.
        series: time histories, or None when not saved.
        samples: the state at requested times, or None when none were requested.
        line_stretch_time: when the lines came out of the bag (x reached the last
            section, the canopy) (s); NaN when the run did not get there, None
            when the case has no ``[snatch]`` table (elastic lines, `._snatch`).
            With a one-section parachute, the time of full stretch.
        line_stretch_rate: the bag's speed away from the vehicle then (m/s); NaN
            or None likewise.
        line_stretch_load: the largest line tension at the bag from line stretch
            to the start of the canopy's pay-out: the hold's peak (the canopy in
            the bag, until ``bag.canopy_release_load``), and the jump to the
            canopy's pay-out tension (N); NaN or None likewise.
        snatch_load: the largest line tension at the bag from line stretch to the
            end of the hold after full stretch (its first peak) (N); NaN or None
            likewise.
        snatch_time: when it occurs (s, from t = 0); NaN or None likewise.
        snatch_event: where it occurs, as `SNATCH_EVENTS` codes: 0
            (``"line_stretch"``, up to full stretch) or 1 (``"full_stretch"``,
            the hold after it); None without ``[snatch]``.
        max_strain: the lines' strain at the snatch load, T / EA; NaN or None
            likewise.
        snatch_series: the hold after full stretch's time histories (``tension``
            is the stretched lines' T, not T_V), one row per segment; None when
            not saved or without ``[snatch]``.
    """

    status: Status
    deployment_time: FloatScalar
    deployed_length: FloatScalar
    rate_at_end: FloatScalar
    vehicle_velocity_at_end: FloatScalar
    altitude_at_end: FloatScalar
    min_tension: FloatScalar
    min_tension_time: FloatScalar
    final_section: IntScalar
    num_steps: IntScalar
    series: Series | None
    samples: "Samples | None" = None
    line_stretch_time: FloatScalar | None = None
    line_stretch_rate: FloatScalar | None = None
    line_stretch_load: FloatScalar | None = None
    snatch_load: FloatScalar | None = None
    snatch_time: FloatScalar | None = None
    snatch_event: IntScalar | None = None
    max_strain: FloatScalar | None = None
    snatch_series: Series | None = None

    def history(self, points_per_step: int = 1) -> dict[str, np.ndarray]:
        """The saved series as flat NumPy arrays in time order (unbatched results).

        Keys: ``t``, ``x``, ``rate``, ``vehicle_velocity``, ``altitude``,
        ``tension``. At a section jump both sides appear, at the same time. With
        ``points_per_step > 1`` each solver step is filled in by cubic Hermite
        interpolation (values and time derivatives at both ends, fourth-order
        accurate), for smooth plots; ``1`` gives the solver's own points. A run that
        ended before its first step (a stall at t = 0, or a solver failure in the
        first segment) has one point: where it ended.
        """
        if self.series is None:
            raise ValueError("this result was computed with save_series=False")
        if not np.asarray(self.series.valid).any():
            return self._end_point()
        return _flat_history(self.series, points_per_step)

    def snatch_history(self, points_per_step: int = 1) -> dict[str, np.ndarray] | None:
        """The snatch phase's series as flat NumPy arrays (keys as `history`, with
        ``tension`` the stretched lines' T), from full stretch to the snatch load;
        None without ``[snatch]``, without saved series or when the phase did not
        run (short of full stretch, or nothing to arrest)."""
        series = self.snatch_series
        if series is None or not np.asarray(series.valid).any():
            return None
        return _flat_history(series, points_per_step)

    def _end_point(self) -> dict[str, np.ndarray]:
        """The history of a run that took no step: its state at the end (which is
        its start), and the tension there, the minimum over that one point."""
        point = {
            "t": self.deployment_time,
            "x": self.deployed_length,
            "rate": self.rate_at_end,
            "vehicle_velocity": self.vehicle_velocity_at_end,
            "altitude": self.altitude_at_end,
            "tension": self.min_tension,
        }
        return {
            key: np.asarray(value, float).reshape(1) for key, value in point.items()
        }


def _flat_history(series: Series, points_per_step: int) -> dict[str, np.ndarray]:
    """A `Series` as flat NumPy arrays in time order (`DeploymentResult.history`)."""
    series = jax.tree.map(np.asarray, series)
    columns = ("x", "rate", "vehicle_velocity", "altitude")
    pieces: list[dict[str, np.ndarray]] = []
    for seg in range(series.time.shape[0]):
        valid = series.valid[seg]
        if not valid.any():
            continue
        t = np.asarray(series.time[seg][valid])
        values = [series.state[seg][valid], series.tension[seg][valid]]
        slopes = [series.state_rate[seg][valid], series.tension_rate[seg][valid]]
        if series.bag_tension is not None and series.bag_tension_rate is not None:
            values.append(series.bag_tension[seg][valid])
            slopes.append(series.bag_tension_rate[seg][valid])
        value_columns, slope_columns = np.column_stack(values), np.column_stack(slopes)
        if points_per_step > 1 and len(t) > 1:
            t, value_columns = _hermite_fill(
                t, value_columns, slope_columns, points_per_step
            )
        piece: dict[str, np.ndarray] = {"t": t, "tension": value_columns[:, 4]}
        piece.update({name: value_columns[:, i] for i, name in enumerate(columns)})
        if series.bag_tension is not None:
            piece["bag_tension"] = value_columns[:, 5]
        pieces.append(piece)
    keys: tuple[str, ...] = ("t", *columns, "tension")
    if series.bag_tension is not None:
        keys = (*keys, "bag_tension")
    return {key: np.concatenate([p[key] for p in pieces]) for key in keys}


def _hermite_fill(t, values, slopes, points_per_step):
    """Cubic Hermite interpolation of ``values`` (points x columns) between the
    points ``t``, ``points_per_step`` sub-points per interval (NumPy)."""
    s = np.linspace(0.0, 1.0, points_per_step, endpoint=False)[None, :, None]
    h = np.diff(t)[:, None, None]
    v0, v1 = values[:-1, None, :], values[1:, None, :]
    d0, d1 = slopes[:-1, None, :] * h, slopes[1:, None, :] * h
    filled = hermite(s, v0, d0, v1, d1)
    times = t[:-1, None] + s[..., 0] * h[..., 0]
    return (
        np.concatenate([times.reshape(-1), t[-1:]]),
        np.concatenate([filled.reshape(-1, values.shape[1]), values[-1:]]),
    )


def _interpolate(query, times, values, slopes, valid):
    """Cubic Hermite interpolation of ``values`` (points x 4) at the times ``query``
    from samples at sorted ``times`` with derivatives ``slopes``; returns which query
    times fall inside the valid points' span, and the values there (fourth-order
    accurate in the step size). Masked arithmetic uses safe values first, so that
    gradients stay finite."""
    n = times.shape[0]
    index = jnp.clip(jnp.searchsorted(times, query, side="right") - 1, 0, n - 2)
    t0, t1 = times[index], times[index + 1]
    pair = valid[index] & valid[index + 1]
    last = valid[index] & ~valid[index + 1] & (query == t0)  # exactly the last point
    span = pair & (t1 > t0) & (query >= t0) & (query <= t1)
    step = jnp.where(span, t1 - t0, 1.0)
    s = jnp.where(span, (query - jnp.where(span, t0, 0.0)) / step, 0.0)[:, None]
    y0 = jnp.where(span[:, None] | last[:, None], values[index], 0.0)
    y1 = jnp.where(span[:, None], values[index + 1], 0.0)
    d0 = jnp.where(span[:, None], slopes[index], 0.0) * step[:, None]
    d1 = jnp.where(span[:, None], slopes[index + 1], 0.0) * step[:, None]
    interpolated = hermite(s, y0, d0, y1, d1)
    return span | last, jnp.where(last[:, None], y0, interpolated)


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
    """Polish an interior minimum of T_V found by the tracker (`._tracking`).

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


class _SnatchCarry(eqx.Module):
    """The hold after full stretch (`_Carry.snatch`): where it is, where its spring
    is slack, the lines' tension there, whether the rocket still burns, whether it
    is over (or never started) and whether a solve failed. Set from the
    deployment's end when the phase starts (`_snatch_start`)."""

    time: FloatScalar
    state: Float[Array, "4"]
    slack_point: FloatScalar
    tension: FloatScalar
    burning: Array
    done: Array
    failed: Array
    num_steps: IntScalar


class _StretchCarry(eqx.Module):
    """Elastic lines' part of the deployment's carry (`_Carry.stretch`): the hold
    at line stretch and the loads from line stretch on (`._snatch`).

    Attributes:
        held: the pay-out is held at line stretch (the canopy in the bag).
        slack_point: where that hold's spring is slack (m).
        line_stretch_time, line_stretch_rate: when the lines came out and the
            bag's rate then (NaN before).
        line_stretch_load, line_stretch_load_time: the largest line tension at
            the bag from line stretch to the start of the canopy's pay-out (NaN
            before line stretch).
        payout_max, payout_max_time: the largest line tension at the bag while
            the canopy pays out (-inf before).
        full_stretch_tension: the line tension at the bag at full stretch, where
            the hold after it starts (N).
        full_stretch_slack, full_stretch_rising: that hold's slack point (m) and
            whether its tension rises at its start (`starting_hold`).
    """

    held: Array
    slack_point: FloatScalar
    line_stretch_time: FloatScalar
    line_stretch_rate: FloatScalar
    line_stretch_load: FloatScalar
    line_stretch_load_time: FloatScalar
    payout_max: FloatScalar
    payout_max_time: FloatScalar
    full_stretch_tension: FloatScalar
    full_stretch_slack: FloatScalar
    full_stretch_rising: Array


class _Carry(eqx.Module):
    """What one segment hands the next (`_run_segment`): where the deployment is,
    which section is at the bag mouth, whether the rocket still burns, how it ended
    (a `Status` item, as diffrax carries ``RESULTS``), the running minimum of T_V,
    and, with a ``[snatch]`` table, the elastic lines' part and the hold after
    full stretch."""

    time: FloatScalar
    state: Float[Array, "4"]
    section: IntScalar
    burning: Array
    done: Array
    status: Status
    min_tension: FloatScalar
    min_tension_time: FloatScalar
    num_steps: IntScalar
    samples: Float[Array, "samples 4"]
    sampled: Array
    stretch: _StretchCarry | None
    snatch: _SnatchCarry | None


@dataclasses.dataclass(frozen=True)
class _Run:
    """The fixed parts of one run, shared by all its segments: the case, the
    dynamics, what to save, how many segments the deployment and the snatch phase
    have, and the diffrax objects of every segment's solve."""

    case: Case
    dynamics: AbstractDynamics
    sample_times: Float[Array, " samples"] | None
    save_series: bool
    save_steps: bool
    burnout_time: FloatScalar | float  # inf without a rocket
    n_sections: int
    # A section each, one more at a rocket's burnout and one for a hold at line
    # stretch (elastic lines and a separate canopy section).
    deployment_segments: int
    snatch_segments: int  # 0 without [snatch]; 1, or 2 for a rocket
    # The section whose end is line stretch (the last but one) where the pay-out
    # can be held; None without elastic lines or with a one-section parachute.
    line_stretch_section: int | None
    solve: dict

    @property
    def elastic(self) -> bool:
        """Whether the lines are elastic (a ``[snatch]`` table, in flight)."""
        return self.snatch_segments > 0


# One diffrax solve serves every segment. The solve's ``args`` are ``(case,
# segment, dynamics, in_snatch)``, and the functions below pick the segment's
# equations with ``lax.cond``: the report's pay-out (eqs. 1-2), or a hold
# (`._snatch`), the segment's ``hold``: at line stretch where the segment is
# ``held``, after full stretch in the scan's last steps (``in_snatch``, the scan's
# step index). ``in_snatch`` is None without [snatch]. The hold's equations appear
# once in the program for both holds, and the pay-out's are the report's alone.
# (In a batch whose lanes differ in ``held`` both branches are evaluated; the
# scan's index is the same in every lane.)


def _by_phase(args, deployment, hold):
    """``deployment(case, segment, dynamics)`` in the pay-out segments,
    ``hold(case, segment.burning, segment.hold, in_snatch)`` in a hold."""
    case, segment, dynamics, in_snatch = args
    if in_snatch is None:
        return deployment(case, segment, dynamics)
    holding = in_snatch if segment.held is None else in_snatch | segment.held
    return jax.lax.cond(
        holding,
        lambda: hold(case, segment.burning, segment.hold, in_snatch),
        lambda: deployment(case, segment, dynamics),
    )


def _field(t, y, args):
    """d(state)/dt: eqs. (1)-(2) (`vector_field`), or a hold's equations
    (`snatch_vector_field`)."""
    return _by_phase(
        args,
        lambda *deployment: vector_field(t, y, deployment),
        lambda case, burning, hold, _: snatch_vector_field(t, y, (case, burning, hold)),
    )


def _event(t, y, args, **kwargs):
    """Falls through zero where the segment ends. Paying out: at the first of the
    section's end (x = end) and a stall (rate = 0), both positive inside a segment
    (see ``_bisection.py``). Held at line stretch: at the first of the release (T =
    R) and the tension's first maximum (dT/dt = 0), ``min(R - T, dT/dt)``; after
    full stretch at that maximum alone."""

    def hold(case, burning, hold, in_snatch):
        tension, slope = _hold_spring(t, y, case, burning, hold)
        release = jnp.where(in_snatch, jnp.inf, release_load(case))
        return jnp.minimum(release - tension, slope)

    return _by_phase(
        args,
        lambda case, segment, dynamics: jnp.minimum(segment.end - y[0], y[1]),
        hold,
    )


def _hold_spring(t, y, case, burning, hold):
    """The lines' tension T in a hold and its rate (`tension_rate`), from one
    forward-mode pass."""

    def spring(time, state):
        forces = snatch_forces(time, state, case, burning, hold)
        return forces.spring_rate * forces.elongation + forces.damping * state[1]

    time = jnp.asarray(t, dtype=float)
    rates = snatch_vector_field(time, y, (case, burning, hold))
    value, slope = jax.jvp(spring, (time, y), (jnp.ones_like(time), rates))
    return jnp.maximum(value, 0.0), slope


def _hold_tensions(t, y, case, burning, hold):
    """(T, T_V) in a hold and their time derivatives: the lines' tension (its rate
    as `tension_rate`'s, the clamp's derivative aside) and the tension at the
    vehicle (`SnatchForces.line_tension`), from one forward-mode pass."""

    def tensions(time, state):
        forces = snatch_forces(time, state, case, burning, hold)
        spring = forces.spring_rate * forces.elongation + forces.damping * state[1]
        return jnp.stack([spring, forces.line_tension])

    time = jnp.asarray(t, dtype=float)
    rates = snatch_vector_field(time, y, (case, burning, hold))
    values, slopes = jax.jvp(tensions, (time, y), (jnp.ones_like(time), rates))
    return (jnp.maximum(values[0], 0.0), values[1]), (slopes[0], slopes[1])


def _save_point(t, y, args):
    """What is saved at a step: the state, the tension (T_V while the canopy is in
    the bag or paying out, the stretched lines' T after full stretch), its time
    derivative, dy/dt, and with elastic lines the line tension at the bag and its
    time derivative."""

    def deployment(case, segment, dynamics):
        field = vector_field(t, y, (case, segment, dynamics))
        if segment.held is None:
            return (y, *tension_and_rate(t, y, case, segment, dynamics), field)
        values, slopes = _tensions_and_rates(t, y, case, segment, dynamics)
        return (y, values[0], slopes[0], field, values[1], slopes[1])

    def hold(case, burning, hold, in_snatch):
        (tension, vehicle), (slope, vehicle_slope) = _hold_tensions(
            t, y, case, burning, hold
        )
        field = snatch_vector_field(t, y, (case, burning, hold))
        return (
            y,
            jnp.where(in_snatch, tension, vehicle),
            jnp.where(in_snatch, slope, vehicle_slope),
            field,
            tension,
            slope,
        )

    return _by_phase(args, deployment, hold)


def _tensions_and_rates(t, y, case, segment, dynamics):
    """(T_V, T_b) and their time derivatives while paying out: the tension at the
    vehicle (eq. 4) and at the bag (eq. A3), from one forward-mode pass."""

    def tensions(state):
        forces = dynamics.forces(t, state, case, segment)
        return jnp.stack([forces.line_tension, forces.bag_tension])

    rates = vector_field(t, y, (case, segment, dynamics))
    return jax.jvp(tensions, (y,), (rates,))


def _tracked_tension(t, y, args):
    """For the tracker (`._tracking`): T_V and dT_V/dt, whose minimum is the run's;
    with elastic lines stacked with -T_b and -dT_b/dt, whose minimum is the largest
    line tension at the bag (read while the canopy pays out). In a hold T_V rises
    from line stretch, where the pay-out before it ended (its minimum there is
    that segment's): the hold tracks the release load, a constant no lower, and
    zeros (the hold after full stretch is not read)."""

    def hold(case, burning, hold, in_snatch):
        zero = jnp.zeros_like(y[0])
        return (
            jnp.stack([zero + release_load(case), zero]),
            jnp.stack([zero, zero]),
        )

    def deployment(case, segment, dynamics):
        if segment.held is None:
            return tension_and_rate(t, y, case, segment, dynamics)
        values, slopes = _tensions_and_rates(t, y, case, segment, dynamics)
        sign = jnp.array([1.0, -1.0])
        return sign * values, sign * slopes

    return _by_phase(args, deployment, hold)


def _solver_parts(settings, adjoint, save_steps: bool, elastic: bool) -> dict:
    """The keyword arguments of ``diffrax.diffeqsolve`` that stay the same from one
    segment to the next: the vector field, what is saved at the end (and at every
    step with ``save_steps``), the event (falls through zero, bisected), the solver
    and the case's tolerances. The minimum of T_V is tracked inside the solver
    (`TrackingSolver`, which reads the solver state at the end), and with elastic
    lines the maximum of the line tension at the bag by a second tracker around the
    first; the points of every step are saved only when a series or samples are
    asked for: under vmap the saved-step buffers (max_steps points per lane)
    dominate the cost."""
    import diffrax

    from .bisection import EventBisection
    from .tracking import tracking_solver

    end = diffrax.SubSaveAt(t1=True, fn=_save_point)
    subs = [diffrax.SubSaveAt(t0=True, steps=True, fn=_save_point), end]
    solver = tracking_solver(adjoint, _tracked_tension)
    del elastic  # the tracker follows the tensions' shape
    return dict(
        terms=diffrax.ODETerm(_field),
        solver=solver,
        saveat=diffrax.SaveAt(subs=subs if save_steps else [end], solver_state=True),
        stepsize_controller=diffrax.PIDController(
            rtol=settings.rtol, atol=settings.atol
        ),
        event=diffrax.Event(
            cond_fn=_event,
            root_finder=EventBisection(),  # type: ignore[call-arg]  # see _bisection.py
            direction=False,
        ),
        max_steps=settings.max_steps,
        adjoint=adjoint,
        throw=False,
    )


class _SegmentEnd(eqx.Module):
    """How one segment ended; every flag is False for a segment after the end."""

    proceed: Array  # the solve succeeded: take its end state
    failed: Array
    full_stretch: Array
    next_section: Array
    stalled: Array
    burnout: Array
    timed_out: Array
    # Elastic lines only (False otherwise): the lines came out (the pay-out of the
    # line-stretch section ended), a hold at line stretch released the canopy, or
    # its tension peaked below the release load.
    line_stretch: Array
    released: Array
    retained: Array


def _solved(solution) -> Array:
    """Whether a solve succeeded (reached its end time or its event)."""
    import diffrax

    return (solution.result == diffrax.RESULTS.successful) | (
        solution.result == diffrax.RESULTS.event_occurred
    )


def _segment_end(
    run: _Run, carry: _Carry, active: Array, segment, solution
) -> _SegmentEnd:
    """Which event ended the segment: the section's end (full stretch if it was the
    last section), a stall, burnout or the time limit; for a hold at line stretch
    the release or the tension's peak; or a solver failure."""
    final_state = solution.ys[-1][0][-1]
    ok = _solved(solution)
    event = solution.event_mask
    # Which of the two the event was: the one that is zero at the event time.
    segment_end_distance = segment.end - final_state[0]
    hit_boundary = event & (segment_end_distance <= final_state[1])
    proceed = active & ok
    false = jnp.zeros_like(proceed)
    released = retained = line_stretch = false
    held = false if segment.held is None else segment.held
    if segment.held is not None:
        # The hold's tension and its rate at the end, as saved there.
        tension, slope = solution.ys[-1][4][-1], solution.ys[-1][5][-1]
        hit_release = event & (release_load(run.case) - tension <= slope)
        released = proceed & held & hit_release
        retained = proceed & held & event & ~hit_release
        line_stretch = (
            proceed & ~held & hit_boundary & (carry.section == run.line_stretch_section)
        )
    paying_out = proceed & ~held
    at_boundary = paying_out & hit_boundary
    hit_stall = event & ~hit_boundary
    last_section = carry.section == run.n_sections - 1
    # A release whose stored elongation is longer than the canopy: out at once.
    released_out = released & (final_state[0] >= run.case.parachute.total_length)
    reached_t1 = proceed & ~event
    burnout = (
        reached_t1 & carry.burning & (run.burnout_time < run.case.simulation.time_limit)
    )
    return _SegmentEnd(
        proceed=proceed,
        failed=active & ~ok,
        full_stretch=(at_boundary & last_section) | released_out,
        next_section=at_boundary & ~last_section,
        stalled=paying_out & hit_stall,
        burnout=burnout,
        timed_out=reached_t1 & ~burnout,
        line_stretch=line_stretch,
        released=released & ~released_out,
        retained=retained,
    )


def _segment_points(solution, valid_run):
    """Every saved point of a segment, both ends included, in time order: times,
    states, tensions, their time derivatives, dy/dt, which points are real and
    (with elastic lines, else None) the line tension at the bag and its rate."""
    steps, final = solution.ys
    times = jnp.concatenate([solution.ts[0], solution.ts[1]])
    order = jnp.argsort(times)
    saved = [jnp.concatenate([s, f])[order] for s, f in zip(steps, final, strict=True)]
    states, tensions, slopes, derivatives = saved[:4]
    bag = tuple(saved[4:6]) if len(saved) > 4 else None
    times = times[order]
    valid = valid_run & jnp.isfinite(times)
    return times, states, tensions, slopes, derivatives, valid, bag


def _series(times, states, tensions, slopes, derivatives, valid, bag) -> Series:
    """One segment's row of `Series`: ``inf`` where a point is not real."""
    return Series(
        time=jnp.where(valid, times, jnp.inf),
        state=jnp.where(valid[:, None], states, jnp.inf),
        tension=jnp.where(valid, tensions, jnp.inf),
        state_rate=jnp.where(valid[:, None], derivatives, jnp.inf),
        tension_rate=jnp.where(valid, slopes, jnp.inf),
        valid=valid,
        bag_tension=None if bag is None else jnp.where(valid, bag[0], jnp.inf),
        bag_tension_rate=None if bag is None else jnp.where(valid, bag[1], jnp.inf),
    )


def _status_after(status: Status, end: _SegmentEnd) -> Status:
    """The run's status after a segment (unchanged by a section end, a release or
    burnout)."""
    # mypy reads an eqx.Enumeration's items as the strings they are declared with.
    status = Status.where(end.full_stretch, Status.full_stretch, status)  # type: ignore[arg-type]
    status = Status.where(end.stalled, Status.stall, status)  # type: ignore[arg-type]
    status = Status.where(end.retained, Status.canopy_retained, status)  # type: ignore[arg-type]
    status = Status.where(end.timed_out, Status.time_limit, status)  # type: ignore[arg-type]
    return Status.where(end.failed, Status.solver_failure, status)  # type: ignore[arg-type]


def _after_full_stretch(case: Case, slack_point) -> Hold:
    """The hold after full stretch: the whole parachute out, the bag arrested if it
    stays attached, the spring slack at ``slack_point``."""
    return Hold(
        deployed_length=case.parachute.total_length,
        slack_point=slack_point,
        bag_on=jnp.asarray(case.bag.attached),
    )


def _at_line_stretch(run: _Run, slack_point) -> Hold:
    """The hold at line stretch: the lines out, the canopy in the bag."""
    lengths = run.case.parachute.lengths
    assert run.line_stretch_section is not None
    return Hold(
        deployed_length=jnp.sum(lengths[: run.line_stretch_section + 1]),
        slack_point=slack_point,
        bag_on=jnp.asarray(True),
    )


def _snatch_start(run: _Run, carry: _Carry) -> _SnatchCarry:
    """The hold after full stretch at the deployment's end ``carry``: it runs only
    where the deployment reached full stretch, something is left to arrest (m_a > 0)
    and the tension rises. The spring carries the tension at the bag of the moment
    before (`starting_hold`, evaluated where full stretch was reached,
    `_stretch_after`)."""
    case = run.case
    stretch = carry.stretch
    assert stretch is not None
    reached = carry.status == Status.full_stretch
    hold = _after_full_stretch(case, stretch.full_stretch_slack)
    something = arrested_mass(case, carry.time, hold) > 0
    return _SnatchCarry(
        time=carry.time,
        state=carry.state,
        slack_point=stretch.full_stretch_slack,
        tension=stretch.full_stretch_tension,
        burning=carry.burning,
        done=~(reached & something & stretch.full_stretch_rising),
        failed=jnp.asarray(False),
        num_steps=jnp.asarray(0),
    )


def _snatch_after(
    run: _Run, carry: _Carry, snatch: _SnatchCarry, in_snatch, solution
) -> tuple[_SnatchCarry, Array]:
    """The snatch part of the carry after a segment, and whether the segment was
    the snatch phase's and its solve succeeded. The phase ends at the tension's
    first maximum (its event), at the phase's end time (full stretch plus
    ``simulation.time_limit``) or at a failure; it goes on after a burnout."""
    active = in_snatch & ~snatch.done
    ok = _solved(solution)
    proceed = active & ok
    reached_end = proceed & ~solution.event_mask
    phase_end = carry.time + run.case.simulation.time_limit
    burnout = reached_end & snatch.burning & (run.burnout_time < phase_end)
    new = _SnatchCarry(
        time=jnp.where(proceed, solution.ts[-1][-1], snatch.time),
        state=jnp.where(proceed, solution.ys[-1][0][-1], snatch.state),
        slack_point=snatch.slack_point,
        tension=jnp.where(proceed, solution.ys[-1][1][-1], snatch.tension),
        burning=snatch.burning & ~burnout,
        done=snatch.done | (active & ~ok) | (proceed & ~burnout),
        failed=snatch.failed | (active & ~ok),
        num_steps=snatch.num_steps
        + jnp.where(active, solution.stats["num_accepted_steps"], 0),
    )
    return new, proceed


def _segment_hold(
    run: _Run, carry: _Carry, in_snatch
) -> tuple[Array | None, Hold | None]:
    """The segment's ``held`` flag and ``hold`` (`Segment`): the hold at line
    stretch in the deployment's segments, the hold after full stretch in the snatch
    phase's; (None, None) without elastic lines."""
    if carry.stretch is None:
        return None, None
    assert carry.snatch is not None
    after = _after_full_stretch(run.case, carry.snatch.slack_point)
    if run.line_stretch_section is None:
        held = jnp.zeros_like(carry.done)
        return held, after
    at_line_stretch = _at_line_stretch(run, carry.stretch.slack_point)
    hold = jax.tree.map(functools.partial(jnp.where, in_snatch), after, at_line_stretch)
    return carry.stretch.held & ~in_snatch, hold


def _stretch_after(
    run: _Run,
    carry: _Carry,
    segment,
    end: _SegmentEnd,
    solution,
    time,
    state,
    bag_maximum: tuple[FloatScalar, FloatScalar],
) -> tuple[_StretchCarry, Float[Array, "4"]]:
    """The elastic lines' carry after a deployment segment that ended at ``time``
    and ``state``, and the state the next segment starts from: after a release, the
    canopy cloth paid out at once picked up (`picked_up`)."""
    case = run.case
    stretch = carry.stretch
    assert stretch is not None and segment.held is not None
    burning = carry.burning & ~end.burnout
    parachute = case.parachute
    # The line tension at the bag at the segment's end, as saved there: the mouth
    # tension of the section paying out, or the spring's tension of a hold.
    tension = solution.ys[-1][4][-1]
    next_state, load = state, stretch.line_stretch_load
    deployed = parachute.total_length
    if run.line_stretch_section is not None:
        hold = _at_line_stretch(run, stretch.slack_point)
        canopy = segment_at(case, run.n_sections - 1, burning)
        # A release (or a hold out at once): the cloth paid out at once.
        cloth = canopy.linear_density * jnp.clip(
            state[0] - hold.deployed_length, 0.0, canopy.end - canopy.start
        )
        releasing = segment.held & end.proceed & (end.released | end.full_stretch)
        next_state = jnp.where(releasing, picked_up(case, state, hold, cloth), state)
        deployed = jnp.where(end.line_stretch, hold.deployed_length, deployed)
    # The hold that begins here, at line stretch or at full stretch, from the
    # tension the lines carry (`starting_hold`).
    begun, slope = starting_hold(
        case,
        time,
        next_state,
        burning,
        deployed,
        end.line_stretch | case.bag.attached,
        tension,
    )
    rising = slope > 0
    holds = end.line_stretch & (tension < release_load(case)) & rising
    if run.line_stretch_section is not None:
        # The line-stretch load: the largest tension from line stretch (a hold's
        # included) to the first instant of the canopy's pay-out (eq. A3 there).
        opening = mouth_tension(time, next_state, case, canopy)
        starts_paying = (end.line_stretch & ~holds) | end.released
        held_or_out = end.line_stretch | (segment.held & end.proceed)
        load = jnp.maximum(load, jnp.where(held_or_out, tension, -jnp.inf))
        load = jnp.maximum(load, jnp.where(starts_paying, opening, -jnp.inf))
    # The canopy's pay-out: the maximum of T_b from the tracker.
    in_canopy = end.proceed & ~segment.held & (carry.section == run.n_sections - 1)
    maximum, maximum_time = bag_maximum
    better = in_canopy & (maximum > stretch.payout_max)
    full = end.full_stretch
    new = _StretchCarry(
        held=(stretch.held & ~end.released) | holds,
        slack_point=jnp.where(end.line_stretch, begun.slack_point, stretch.slack_point),
        line_stretch_time=jnp.where(end.line_stretch, time, stretch.line_stretch_time),
        line_stretch_rate=jnp.where(
            end.line_stretch, state[1], stretch.line_stretch_rate
        ),
        line_stretch_load=load,
        line_stretch_load_time=jnp.where(
            load > stretch.line_stretch_load, time, stretch.line_stretch_load_time
        ),
        payout_max=jnp.where(better, maximum, stretch.payout_max),
        payout_max_time=jnp.where(better, maximum_time, stretch.payout_max_time),
        full_stretch_tension=jnp.where(full, tension, stretch.full_stretch_tension),
        full_stretch_slack=jnp.where(
            full, begun.slack_point, stretch.full_stretch_slack
        ),
        full_stretch_rising=jnp.where(full, rising, stretch.full_stretch_rising),
    )
    return new, next_state


def _run_segment(run: _Run, carry: _Carry, index) -> tuple[_Carry, Series | None]:
    """Integrate one segment (a section, the rocket's burn inside one, a hold at line
    stretch, or the snatch phase) from where the carry is to its first event,
    burnout or the time limit (``jax.lax.scan``'s step ``index``: a segment after
    the end changes nothing)."""
    import diffrax

    from .tracking import close

    case, dynamics = run.case, run.dynamics
    time_limit = case.simulation.time_limit
    snatch, in_snatch = carry.snatch, None
    active = ~carry.done
    t0, y0, burning = carry.time, carry.state, carry.burning
    end_time = jnp.where(burning, jnp.minimum(run.burnout_time, time_limit), time_limit)
    if snatch is not None:
        in_snatch = index >= run.deployment_segments
        starting = index == run.deployment_segments
        snatch = jax.tree.map(
            functools.partial(jnp.where, starting), _snatch_start(run, carry), snatch
        )
        carry = dataclasses.replace(carry, snatch=snatch)
        phase_end = carry.time + time_limit
        snatch_end_time = jnp.where(
            snatch.burning, jnp.minimum(run.burnout_time, phase_end), phase_end
        )
        t0 = jnp.where(in_snatch, snatch.time, t0)
        y0 = jnp.where(in_snatch, snatch.state, y0)
        burning = jnp.where(in_snatch, snatch.burning, burning)
        end_time = jnp.where(in_snatch, snatch_end_time, end_time)
        active = jnp.where(in_snatch, ~snatch.done, active)
    held, hold = _segment_hold(run, carry, in_snatch)
    segment = segment_at(case, carry.section, burning, held, hold)
    solution = diffrax.diffeqsolve(
        t0=t0,
        t1=jnp.where(active, jnp.maximum(end_time, t0), t0),
        dt0=None,
        y0=y0,
        args=(case, segment, dynamics, in_snatch),
        **run.solve,
    )
    final = solution.ys[-1]
    final_time = solution.ts[-1][-1]
    final_state = final[0][-1]
    deploying = ~carry.done if in_snatch is None else ~carry.done & ~in_snatch
    end = _segment_end(run, carry, deploying, segment, solution)
    proceed = end.proceed
    next_state = final_state
    stretch = carry.stretch
    if run.elastic:
        # The tracker's two quantities: T_V (its minimum) and -T_b (the largest
        # line tension at the bag).
        tracked = close(
            solution.solver_state,
            final_time,
            jnp.stack([final[1][-1], -final[4][-1]]),
            jnp.stack([final[2][-1], -final[5][-1]]),
        )
        minimum = jax.tree.map(lambda leaf: leaf[0], tracked)
        bag_maximum = (-tracked.value[1], tracked.time[1])
    else:
        minimum = close(solution.solver_state, final_time, final[1][-1], final[2][-1])
    if snatch is not None:
        snatch, snatch_proceed = _snatch_after(run, carry, snatch, in_snatch, solution)
        proceed = proceed | snatch_proceed
        assert stretch is not None
        stretch, next_state = _stretch_after(
            run, carry, segment, end, solution, final_time, final_state, bag_maximum
        )

    args = (case, segment, dynamics)
    if segment.held is not None:
        # The polish integrates the pay-out's equations: not a hold's, whose T_V
        # rises from line stretch (its cubic minimum is kept).
        minimum = dataclasses.replace(
            minimum, interior=minimum.interior & ~segment.held
        )
    seg_min, seg_min_time = _refine_minimum(args, minimum)
    seg_min = jnp.where(end.proceed, seg_min, jnp.inf)
    better = seg_min < carry.min_tension
    samples, sampled = carry.samples, carry.sampled
    series = None
    if run.save_steps:
        points = _segment_points(solution, proceed)
        if run.sample_times is not None:
            # States at the requested times inside this deployment segment: cubic
            # Hermite interpolation between the saved steps (states and their
            # derivatives).
            times, states, _, _, derivatives, valid, _ = points
            inside, evaluated = _interpolate(
                run.sample_times, times, states, derivatives, valid & end.proceed
            )
            samples = jnp.where(inside[:, None], evaluated, samples)
            sampled = sampled | inside
        if run.save_series:
            series = _series(*points)
    new = _Carry(
        time=jnp.where(end.proceed, final_time, carry.time),
        state=jnp.where(end.proceed, next_state, carry.state),
        section=carry.section + end.next_section.astype(carry.section.dtype),
        burning=carry.burning & ~end.burnout,
        done=carry.done
        | end.failed
        | end.full_stretch
        | end.stalled
        | end.timed_out
        | end.retained,
        status=_status_after(carry.status, end),
        min_tension=jnp.where(better, seg_min, carry.min_tension),
        min_tension_time=jnp.where(better, seg_min_time, carry.min_tension_time),
        num_steps=carry.num_steps
        + jnp.where(deploying, solution.stats["num_accepted_steps"], 0),
        samples=samples,
        sampled=sampled,
        stretch=stretch,
        snatch=snatch,
    )
    return new, series


def _initial_carry(run: _Run) -> _Carry:
    """The carry at t = 0: the pack at the mouth at the system's initial rate, the
    rocket burning, and a stall if the forces cannot start a pack at rest."""
    case, system = run.case, run.case.system
    state0 = jnp.stack(
        [
            jnp.zeros_like(system.initial_rate),
            system.initial_rate,
            case.flight.velocity,
            case.flight.altitude,
        ]
    )
    burning0 = jnp.asarray(system.burnout_time is not None) & (run.burnout_time > 0)
    forces0 = run.dynamics.forces(0.0, state0, case, segment_at(case, 0, burning0))
    # A pack at rest that the forces cannot start moving has stalled at t = 0.
    stalled0 = (state0[1] <= 0) & (forces0.deployment_acceleration <= 0)
    n_samples = 0 if run.sample_times is None else run.sample_times.shape[0]
    zero_time = jnp.zeros_like(case.simulation.time_limit)
    stretch = snatch = None
    if run.elastic:
        nan = jnp.full_like(zero_time, jnp.nan)
        stretch = _StretchCarry(
            held=jnp.asarray(False),
            slack_point=zero_time,
            line_stretch_time=nan,
            line_stretch_rate=nan,
            line_stretch_load=jnp.full_like(zero_time, -jnp.inf),
            line_stretch_load_time=nan,
            payout_max=jnp.full_like(zero_time, -jnp.inf),
            payout_max_time=nan,
            full_stretch_tension=zero_time,
            full_stretch_slack=case.parachute.total_length,
            full_stretch_rising=jnp.asarray(False),
        )
        # A placeholder until the phase starts (`_snatch_start`).
        snatch = _SnatchCarry(
            time=zero_time,
            state=state0,
            slack_point=case.parachute.total_length,
            tension=zero_time,
            burning=burning0,
            done=jnp.asarray(True),
            failed=jnp.asarray(False),
            num_steps=jnp.asarray(0),
        )
    return _Carry(
        time=zero_time,
        state=state0,
        section=jnp.asarray(0),
        burning=burning0,
        done=stalled0,
        # (mypy reads the Status items as str, as in _status_after)
        status=Status.where(stalled0, Status.stall, Status.time_limit),  # type: ignore[arg-type]
        min_tension=forces0.line_tension,
        min_tension_time=zero_time,
        num_steps=jnp.asarray(0),
        samples=jnp.broadcast_to(state0, (n_samples, 4)),
        sampled=jnp.zeros((n_samples,), dtype=bool),
        stretch=stretch,
        snatch=snatch,
    )


class _SnatchFields(TypedDict, total=False):
    """`DeploymentResult`'s elastic-line fields, set when the case has
    ``[snatch]``."""

    line_stretch_time: FloatScalar
    line_stretch_rate: FloatScalar
    line_stretch_load: FloatScalar
    snatch_load: FloatScalar
    snatch_time: FloatScalar
    snatch_event: IntScalar
    max_strain: FloatScalar
    snatch_series: Series | None


def _snatch_fields(run: _Run, final: _Carry, series: Series | None) -> _SnatchFields:
    """The loads from line stretch to the end of the hold after full stretch (NaN
    where the run did not reach line stretch)."""
    case = run.case
    stretch, snatch = final.stretch, final.snatch
    assert stretch is not None and snatch is not None and case.snatch is not None
    reached = final.status == Status.full_stretch
    # After full stretch: the hold's peak, or the tension at full stretch where
    # the hold did not run (nothing to arrest, or a tension that falls at once).
    ran = snatch.time > final.time
    peak = jnp.where(ran, snatch.tension, stretch.full_stretch_tension)
    peak = jnp.where(reached, peak, -jnp.inf)
    if run.line_stretch_section is None:
        # One section: the lines and the canopy come out together.
        line_time = jnp.where(reached, final.time, jnp.nan)
        line_rate = jnp.where(reached, final.state[1], jnp.nan)
        line_load, line_load_time = peak, snatch.time
    else:
        line_time, line_rate = stretch.line_stretch_time, stretch.line_stretch_rate
        line_load = stretch.line_stretch_load
        line_load_time = stretch.line_stretch_load_time
    before = jnp.maximum(line_load, stretch.payout_max)
    before_time = jnp.where(
        line_load >= stretch.payout_max, line_load_time, stretch.payout_max_time
    )
    after = peak > before
    load = jnp.maximum(before, peak)
    line_stretched = ~jnp.isnan(line_time)
    nan = jnp.full_like(load, jnp.nan)
    return _SnatchFields(
        line_stretch_time=line_time,
        line_stretch_rate=line_rate,
        line_stretch_load=jnp.where(line_stretched, line_load, nan),
        snatch_load=jnp.where(line_stretched, load, nan),
        snatch_time=jnp.where(
            line_stretched, jnp.where(after, snatch.time, before_time), nan
        ),
        snatch_event=jnp.where(after, 1, 0),
        max_strain=jnp.where(line_stretched, load / case.snatch.stiffness, nan),
        snatch_series=series,
    )


def _deployed_length(run: _Run, final: _Carry) -> FloatScalar:
    """x at the end: the lines' length where the canopy stayed in the bag (the
    state's x is then the bag's distance), else the state's x."""
    x = final.state[0]
    if final.stretch is None or run.line_stretch_section is None:
        return x
    lines = _at_line_stretch(run, final.stretch.slack_point).deployed_length
    return jnp.where(final.stretch.held, lines, x)


# Traced with equinox's checks as NaN: a program that differentiates it has no host
# callback, so that the persistent cache keeps it (`._checks`).
@checks_as_nan()
def simulate_case(
    case: Case,
    *,
    save_series: bool = True,
    dynamics: AbstractDynamics = FLIGHT,
    sample_times: Float[Array, " samples"] | None = None,
    adjoint: "diffrax.AbstractAdjoint | None" = None,
) -> DeploymentResult:
    """Simulate the deployment of ``case`` with its ``deployment.system``.

    Args:
        case: the case.
        save_series: keep the time histories at every solver step (``series``).
        dynamics: [`FlightDynamics`][deployjax.FlightDynamics] (eqs. 1-2, the default)
            or [`GroundTestDynamics`][deployjax.GroundTestDynamics] (the vertical ground
            test, eq. C1).
        sample_times: optional increasing times (s) at which to report the state
            (``result.samples``), interpolated between solver steps (cubic Hermite).
        adjoint: how diffrax differentiates the solve. The default (``None``,
            `REVERSE_MODE`) supports reverse mode (``jax.grad``);
            `FORWARD_MODE` (``diffrax.ForwardMode()``) supports forward mode
            (``jax.jvp``, ``jax.jacfwd``), which every derivative deployjax and
            optimize compute use.

    Not jitted: [`simulate`][deployjax.simulate] is the jitted entry point.
    Differentiable with respect to every array leaf of ``case``, vmappable over stacked
    cases.
    """
    if adjoint is None:
        adjoint = _adjoints()["REVERSE_MODE"]
    if sample_times is not None:
        sample_times = jnp.asarray(sample_times, dtype=float)
    system = case.system
    has_burnout = system.burnout_time is not None
    n_sections = len(case.parachute.sections)
    save_steps = save_series or sample_times is not None
    # Elastic lines: a [snatch] table, in flight (the ground test's lines are rigid).
    elastic = case.snatch is not None and isinstance(dynamics, FlightDynamics)
    holds = elastic and n_sections > 1  # a hold at line stretch is possible
    # One segment per section, one more at burnout, one more for a hold.
    deployment_segments = n_sections + (1 if has_burnout else 0) + (1 if holds else 0)
    # The snatch phase: one segment, or two for a rocket that burns out in it.
    snatch_segments = 0 if not elastic else (2 if has_burnout else 1)
    run = _Run(
        case=case,
        dynamics=dynamics,
        sample_times=sample_times,
        save_series=save_series,
        save_steps=save_steps,
        burnout_time=jnp.inf if not has_burnout else system.burnout_time,
        n_sections=n_sections,
        deployment_segments=deployment_segments,
        snatch_segments=snatch_segments,
        line_stretch_section=n_sections - 2 if holds else None,
        solve=_solver_parts(case.simulation, adjoint, save_steps, elastic),
    )
    final, series = jax.lax.scan(
        functools.partial(_run_segment, run),
        _initial_carry(run),
        xs=jnp.arange(deployment_segments + snatch_segments),
    )
    status, num_steps = final.status, final.num_steps
    snatch: _SnatchFields = {}
    if final.snatch is not None:
        snatch_series = None
        if series is not None:
            # The scan's rows: the deployment's segments, then the snatch phase's.
            snatch_series = jax.tree.map(
                lambda leaf: leaf[deployment_segments:], series
            )
            series = jax.tree.map(lambda leaf: leaf[:deployment_segments], series)
        # (mypy reads the Status items as str, as in _status_after)
        status = Status.where(final.snatch.failed, Status.solver_failure, status)  # type: ignore[arg-type]
        num_steps = num_steps + final.snatch.num_steps
        snatch = _snatch_fields(run, final, snatch_series)
    return DeploymentResult(
        status=status,
        deployment_time=final.time,
        deployed_length=_deployed_length(run, final),
        rate_at_end=final.state[1],
        vehicle_velocity_at_end=final.state[2],
        altitude_at_end=final.state[3],
        min_tension=final.min_tension,
        min_tension_time=final.min_tension_time,
        final_section=final.section,
        num_steps=num_steps,
        series=series,
        samples=None
        if sample_times is None
        else Samples(
            time=sample_times,
            state=jnp.where(final.sampled[:, None], final.samples, final.state),
            valid=final.sampled,
        ),
        **snatch,
    )


#: Jitted, with the traced program kept on disk per case structure (`._store`).
_simulate_jit = StoredFunction(simulate_case, name="deployjax.simulate")


def canonical_case(case: Case) -> Case:
    """``case`` as the compiled functions take it: every numeric leaf a strongly
    typed float array, and the case's and sections' names (labels the simulation
    does not read) empty.

    ``eqx.tree_at(..., case, jnp.asarray(900.0))`` makes a *weakly* typed leaf, and a
    jitted function compiles again for a change of weak type; names are static
    fields, so two cases that differ only in their labels would compile twice.
    Normalising first keeps one compiled function per case structure. With elastic
    lines and a canopy section, a release load left out is its default, 0, as a
    leaf: a case with the key and one without share their programs.
    """
    parachute = case.parachute
    sections = tuple(dataclasses.replace(s, name="") for s in parachute.sections)
    bag = case.bag
    if (
        case.snatch is not None
        and bag.canopy_release_load is None
        and len(sections) > 1
    ):
        bag = dataclasses.replace(bag, canopy_release_load=jnp.zeros_like(bag.mass))
    unnamed = dataclasses.replace(
        case,
        name="",
        parachute=dataclasses.replace(parachute, sections=sections),
        bag=bag,
    )
    return jax.tree.map(lambda leaf: jnp.asarray(leaf, dtype=float), unnamed)


def simulate(
    case: Case,
    *,
    save_series: bool = True,
    dynamics: AbstractDynamics = FLIGHT,
    sample_times: Float[Array, " samples"] | None = None,
    adjoint: "diffrax.AbstractAdjoint | None" = None,
) -> DeploymentResult:
    """Simulate the deployment of ``case`` (jitted
    [`simulate_case`][deployjax.simulate_case]).

    Compiled once per case structure (number of sections, system, atmosphere model,
    solver settings) and reused for any parameter values; ``sample_times`` are padded
    to the next power of two, at least 256 (the last time repeated), and the samples
    cut back, so that requests of different lengths share a program. Under
    ``jax.vmap`` or ``jax.grad`` call [`simulate_case`][deployjax.simulate_case] (or
    this function) inside your own transformation.
    """
    run = functools.partial(
        _simulate_jit,
        canonical_case(case),
        save_series=save_series,
        dynamics=dynamics,
        adjoint=adjoint,
    )
    if sample_times is None:
        return run(sample_times=None)
    sample_times = jnp.asarray(sample_times, dtype=float)
    count = sample_times.shape[0]
    if count == 0:
        return run(sample_times=sample_times)
    # Padded with the last time repeated (`padded_length`), then cut back.
    pad = (0, padded_length(count) - count)
    result = run(sample_times=jnp.pad(sample_times, pad, mode="edge"))
    assert result.samples is not None
    samples = jax.tree.map(lambda leaf: leaf[:count], result.samples)
    return dataclasses.replace(result, samples=samples)


def prepare_simulation(case: Case, *, save_series: bool = True) -> bool:
    """Get `simulate`'s program for ``case``'s structure ready without running it:
    loaded from the store, or traced now and compiled in a background thread
    (`StoredFunction.precompile`), so that the caller traces something else
    meanwhile (the trade report prepares its three designs' simulations while the
    trade study runs). Returns False when no program can be kept for it."""
    return _simulate_jit.precompile(
        canonical_case(case),
        save_series=save_series,
        dynamics=FLIGHT,
        adjoint=None,
        sample_times=None,
    )


def padded_length(points: int) -> int:
    """The number of sample times `simulate` compiles for ``points`` of them: the
    next power of two, at least 256. Requests of different lengths (the time grids
    of ground-test recordings) then share one compiled program per power of two,
    where each length compiled its own (7-15 s each in the test suite's profile on
    a 2-core machine). The ground-test fit calls `simulate_case` on its data as
    given, unpadded."""
    return max(256, 1 << (points - 1).bit_length())
