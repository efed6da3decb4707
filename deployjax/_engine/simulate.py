"""The deployment simulation: eqs. (1)-(2) integrated with diffrax up to full stretch,
stall or the time limit, and through the snatch phase with elastic lines.

The run is integrated piecewise, one segment per section and, for a rocket, one more
at burnout. Each segment ends at an event located by root finding (the section's end,
or the deployment rate reaching zero) or, for burnout and the time limit, at its
final time. The right-hand side is therefore smooth inside every segment, and the
times of section ends and of burnout are differentiable: gradients with respect to a
section's length or the rocket's total impulse are exact, not smeared.

This module holds the entry points (`simulate_case`, `simulate`, the stored
program); the segments are in `segment`, the snatch bookkeeping in `stretch`, the
carried state in `carry`, the results in `result`.
"""

import dataclasses
import functools
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from .._model.case import Case, require_case
from .._model.dynamics import (
    AbstractDynamics,
    FlightDynamics,
    segment_at,
)
from .._runtime.checks import checks_as_nan
from .._runtime.store import StoredFunction
from .._types import ArrayLike, Float
from .status import Status

if TYPE_CHECKING:
    import diffrax


from .carry import _Carry, _Run, _SnatchCarry, _SnatchFields, _StretchCarry
from .inflation import opening_fields, run_inflation
from .result import DeploymentResult, Samples
from .segment import _run_segment, _solver_parts
from .stretch import _deployed_length, _snatch_fields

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
    # for: importing diffrax is left to the processes that trace.
    if name in ("FORWARD_MODE", "REVERSE_MODE"):
        return _adjoints()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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


def _with_snatch(run: _Run, final: _Carry, series, status, num_steps):
    """The deployment's series, the status and the step count with the snatch
    phase's (its failure a ``solver_failure``), and the snatch fields (none
    without elastic lines)."""
    snatch: _SnatchFields = {}
    if final.snatch is None:
        return series, status, num_steps, snatch
    snatch_series = None
    if series is not None:
        # The scan's rows: the deployment's segments, then the snatch phase's.
        rows = run.deployment_segments
        snatch_series = jax.tree.map(lambda leaf: leaf[rows:], series)
        series = jax.tree.map(lambda leaf: leaf[:rows], series)
    # (mypy reads the Status items as str, as in _status_after)
    status = Status.where(final.snatch.failed, Status.solver_failure, status)  # type: ignore[arg-type]
    num_steps = num_steps + final.snatch.num_steps
    return series, status, num_steps, _snatch_fields(run, final, snatch_series)


# Traced with equinox's checks as NaN: a program that differentiates it has no host
# callback, so that the persistent cache keeps it (`deployjax._runtime.checks`).
@checks_as_nan()
def simulate_case(
    case: Case,
    *,
    save_series: bool = True,
    dynamics: AbstractDynamics = FLIGHT,
    sample_times: Float[ArrayLike, " samples"] | None = None,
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
    require_case(case)
    if adjoint is None:
        adjoint = _adjoints()["REVERSE_MODE"]
    if sample_times is not None:
        sample_times = jnp.asarray(sample_times, dtype=float)
    system = case.system
    burnout_time = system.burnout_time
    has_burnout = burnout_time is not None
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
        burnout_time=jnp.inf if burnout_time is None else burnout_time,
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
    series, status, num_steps, snatch = _with_snatch(
        run, final, series, status, num_steps
    )
    opening: dict = {}
    if case.inflation is not None and isinstance(dynamics, FlightDynamics):
        status, num_steps, opening = opening_fields(
            run_inflation(case, final, elastic, run.burnout_time, adjoint, save_series),
            status,
            num_steps,
        )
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
        **opening,
    )


#: Jitted, with the traced program kept on disk per case structure (`deployjax._runtime.store`).
_simulate_jit = StoredFunction(
    simulate_case,
    name="deployjax.simulate",
    label="the simulation",
)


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

    Raises:
        TypeError: ``case`` is not a [`Case`][deployjax.Case].
    """
    require_case(case)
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
    sample_times: Float[ArrayLike, " samples"] | None = None,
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
    sample_times = _checked_sample_times(sample_times)
    count = sample_times.shape[0]
    if count == 0:
        return run(sample_times=sample_times)
    # Padded with the last time repeated (`padded_length`), then cut back.
    pad = (0, padded_length(count) - count)
    result = run(sample_times=jnp.pad(sample_times, pad, mode="edge"))
    assert result.samples is not None
    samples = jax.tree.map(lambda leaf: leaf[:count], result.samples)
    return dataclasses.replace(result, samples=samples)


def _checked_sample_times(sample_times) -> jax.Array:
    """``sample_times`` as a float array: one dimension, finite, non-decreasing (a
    traced array is taken as it is), else a `ValueError` naming it."""
    try:
        times = jnp.asarray(sample_times, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(
            f"sample_times: expected an array of times (s), got "
            f"{type(sample_times).__name__}"
        ) from None
    if times.ndim != 1:
        raise ValueError(
            f"sample_times: expected one dimension, got shape {times.shape}"
        )
    if not isinstance(times, jax.core.Tracer):
        values = np.asarray(times)
        if not np.all(np.isfinite(values)):
            raise ValueError("sample_times: every time must be finite")
        if np.any(np.diff(values) < 0):
            raise ValueError("sample_times: must be non-decreasing")
    return times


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
    where each length would compile its own. The ground-test fit calls `simulate_case` on its data as
    given, unpadded."""
    return max(256, 1 << (points - 1).bit_length())
