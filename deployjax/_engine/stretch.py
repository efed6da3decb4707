"""Line stretch, full stretch and the snatch: the bookkeeping of the elastic phases between segments (when a hold begins and ends, the loads at each event)."""

import functools
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp

from .._model.case import Case
from .._model.dynamics import (
    mouth_tension,
    segment_at,
)
from .._model.snatch import (
    Hold,
    arrested_mass,
    picked_up,
    release_load,
    starting_hold,
)
from .._types import Array, Float, FloatScalar
from .status import Status

if TYPE_CHECKING:
    pass

from .carry import (
    _Carry,
    _Run,
    _SegmentEnd,
    _SnatchCarry,
    _SnatchFields,
    _solved,
    _StretchCarry,
)
from .result import Series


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
