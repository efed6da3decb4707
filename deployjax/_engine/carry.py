"""The state carried from segment to segment of a run (`jax.lax.scan`'s carry) and the static description of a run."""

import dataclasses
from typing import TYPE_CHECKING, TypedDict

import equinox as eqx

from .._model.case import Case
from .._model.dynamics import (
    AbstractDynamics,
)
from .._types import Array, Float, FloatScalar, IntScalar
from .status import Status

if TYPE_CHECKING:
    pass

from .result import Series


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
    at line stretch and the loads from line stretch on (`deployjax._model.snatch`).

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
