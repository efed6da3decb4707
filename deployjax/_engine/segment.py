"""One integration segment: the vector field of its phase (pay-out or hold), its event, the solver, and how the segment ended."""

import dataclasses
import functools
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp

from .._model.dynamics import (
    segment_at,
    tension_and_rate,
    vector_field,
)
from .._model.snatch import (
    release_load,
    snatch_forces,
    snatch_vector_field,
)
from .._types import Array

if TYPE_CHECKING:
    pass

from .carry import _Carry, _Run, _SegmentEnd, _solved
from .history import _interpolate
from .polish import _refine_minimum
from .result import Series
from .stretch import (
    _segment_hold,
    _snatch_after,
    _snatch_start,
    _status_after,
    _stretch_after,
)

# One diffrax solve serves every segment. The solve's ``args`` are ``(case,
# segment, dynamics, in_snatch)``, and the functions below pick the segment's
# equations with ``lax.cond``: the report's pay-out (eqs. 1-2), or a hold
# (`deployjax._model.snatch`), the segment's ``hold``: at line stretch where the segment is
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
    (see ``event_root.py``). Held at line stretch: at the first of the release (T =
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
    """For the tracker (`deployjax._engine.tracking`): T_V and dT_V/dt, whose minimum is the run's;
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
    step with ``save_steps``), the event (falls through zero, found by
    `EventIllinois`), the solver and the case's tolerances. The minimum of T_V is tracked inside the solver
    (`TrackingSolver`, which reads the solver state at the end), and with elastic
    lines the maximum of the line tension at the bag by a second tracker around the
    first; the points of every step are saved only when a series or samples are
    asked for: under vmap the saved-step buffers (max_steps points per lane)
    dominate the cost."""
    import diffrax

    from .event_root import EventIllinois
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
            root_finder=EventIllinois(),  # type: ignore[call-arg]  # see event_root.py
            direction=False,
        ),
        max_steps=settings.max_steps,
        adjoint=adjoint,
        throw=False,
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


def _segment_start(run: _Run, carry: _Carry, index):
    """Where segment ``index`` starts: the carry (with the snatch phase's start
    filled in at its first segment), whether it is in the snatch phase, and its
    ``(t0, y0, burning, end_time, active)``."""
    time_limit = run.case.simulation.time_limit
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
    return carry, in_snatch, (t0, y0, burning, end_time, active)


def _segment_saved(run: _Run, carry: _Carry, solution, proceed, end):
    """The carry's samples (states at the requested times inside this segment) and
    the segment's saved series, as the run asks for them."""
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
    return samples, sampled, series


def _run_segment(run: _Run, carry: _Carry, index) -> tuple[_Carry, Series | None]:
    """Integrate one segment (a section, the rocket's burn inside one, a hold at line
    stretch, or the snatch phase) from where the carry is to its first event,
    burnout or the time limit (``jax.lax.scan``'s step ``index``: a segment after
    the end changes nothing)."""
    import diffrax

    from .tracking import close

    case, dynamics = run.case, run.dynamics
    carry, in_snatch, (t0, y0, burning, end_time, active) = _segment_start(
        run, carry, index
    )
    snatch = carry.snatch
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
    samples, sampled, series = _segment_saved(run, carry, solution, proceed, end)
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
