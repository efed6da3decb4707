"""Derivatives of the smoothed failure probability over fixed draws (`failure_sensitivity`), by forward mode through the simulation."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._engine.simulate import canonical_case, simulate_case
from .._model.case import Case
from .._model.paths import get_parameter, set_parameters
from .._runtime.keys import XLA_DEFAULTS
from .._runtime.store import stored_jit
from .draws import _draw, _physical_bounds
from .failure import (
    SMOOTHING,
    failure_modes,
    late_shortfall,
    opening_shortfall,
    slack_shortfall,
    smoothed_failures,
    snatch_shortfall,
    stall_shortfall,
)


def _smooth_failure(result, case, smoothing):
    """The smoothed failure indicators (`deployjax._studies.failure.smoothed_failures`) of
    one sample, stacked in the order of `failure_modes(case)`; widths
    ``smoothing``."""
    constraints = case.constraints
    snatch = opening = None
    if constraints.max_snatch_load is not None:
        snatch = snatch_shortfall(result.snatch_load, constraints.max_snatch_load)
    if constraints.max_opening_load is not None:
        opening = opening_shortfall(result.opening_load, constraints.max_opening_load)
    smoothed = smoothed_failures(
        slack_shortfall(result.min_tension, constraints.min_tension),
        stall_shortfall(result.deployed_length, case.parachute.total_length),
        late_shortfall(result.deployment_time, constraints.max_deployment_time),
        smoothing,
        snatch,
        opening,
    )
    return jnp.stack([smoothed[mode] for mode in failure_modes(case)])


def _smooth_total(x, paths, indices, weights, key, case, lows, highs, smoothing, modes):
    """Weighted sums of the smoothed indicators of ``modes`` (indices into
    `failure_modes(case)`) over a chunk, as a function of x."""

    from .._engine.simulate import FORWARD_MODE

    def total(x):
        changed = set_parameters(case, {p: x[i] for i, p in enumerate(paths)})
        dispersions = changed.dispersions
        base = changed.without_study_settings()
        names = [d.parameter for d in dispersions]

        def one(index):
            values = _draw(index, key, base, dispersions, lows, highs)
            sample = set_parameters(base, {p: values[j] for j, p in enumerate(names)})
            result = simulate_case(sample, save_series=False, adjoint=FORWARD_MODE)
            return _smooth_failure(result, sample, smoothing)[jnp.asarray(modes)]

        smooth = jax.vmap(one)(indices)
        return jnp.sum(smooth * weights[:, None], axis=0)

    return total


@stored_jit(
    name="deployjax.smooth_chunk",
    cpu_options=XLA_DEFAULTS,
    label="the smoothed failure probabilities",
)
def _smooth_chunk(
    x, paths, indices, weights, key_data, case, lows, highs, smoothing, modes
):
    """The chunk's sums and their Jacobian in x, by forward mode (one tangent per
    parameter, batched with the samples): for the few parameters of a design or a
    sensitivity study it compiles faster than reverse mode and runs faster
    (docs/performance-history.md), with the same values."""
    key = jax.random.wrap_key_data(key_data)
    total = _smooth_total(
        x, paths, indices, weights, key, case, lows, highs, smoothing, modes
    )
    jacobian, value = jax.jacfwd(lambda x: (total(x),) * 2, has_aux=True)(x)
    return value, jacobian


def failure_sensitivity(
    case: Case,
    parameters,
    samples: int,
    *,
    seed: int = 0,
    chunk_size: int = 512,
    smoothing: dict[str, float] | None = None,
    modes: tuple[str, ...] | None = None,
) -> dict:
    """d P(failure) / d parameter by differentiating smoothed failure indicators
    over a fixed set of draws (common random numbers: samples 0 .. samples - 1 of
    ``seed``, as [`monte_carlo`][deployjax.monte_carlo] draws them).

    Args:
        case: a case with ``[[dispersions]]``.
        parameters: paths to differentiate with respect to: any numeric parameter,
            including the dispersions' own settings (``"dispersions[0].std"``).
        samples: the number of draws.
        seed: the seed.
        chunk_size: samples per compiled batch.
        smoothing: widths of the logistic indicators, as
            [`SMOOTHING`][deployjax.SMOOTHING] (slack: N of tension below
            ``min_tension``; stall: m of missing length; late: s past
            ``max_deployment_time``; snatch: N of snatch load above
            ``max_snatch_load``). Narrower is less biased and noisier.
        modes: the failure modes to compute (of
            [`failure_modes(case)`][deployjax.failure_modes]: ``snatch`` only for a
            case that sets ``constraints.max_snatch_load``); default all of them.

    Returns:
        ``{"smoothed": {mode: P}, "gradient": {mode: {path: dP/dp}}}`` for the
        ``modes``. The smoothed probabilities differ
        from [`monte_carlo`][deployjax.monte_carlo]'s counts by the smoothing bias; the
        gradient is the exact derivative of the smoothed estimate (checked against
        central differences with the same draws).
    """
    if not case.dispersions:
        raise ValueError("the case has no [[dispersions]] to draw from")
    parameters = tuple(parameters)
    known = failure_modes(case)
    modes = known if modes is None else tuple(modes)
    unknown = [m for m in modes if m not in known]
    if unknown or not modes:
        raise ValueError(f"modes: expected some of {known}, got {modes}")
    mode_indices = tuple(known.index(m) for m in modes)
    smoothing = {**SMOOTHING, **(smoothing or {})}
    for mode in ("snatch", "opening"):
        if mode not in known:  # a case without the mode: its width means nothing
            smoothing.pop(mode, None)
    full = canonical_case(case)
    x = jnp.asarray([float(get_parameter(full, p)) for p in parameters])
    lows, highs = _physical_bounds(case)
    key = jax.random.key_data(jax.random.key(seed))
    chunk = min(chunk_size, samples)
    value = np.zeros(len(modes))
    jacobian = np.zeros((len(modes), len(parameters)))
    widths = {k: jnp.asarray(v, float) for k, v in smoothing.items()}
    for first in range(0, samples, chunk):
        indices = np.minimum(np.arange(first, first + chunk), samples - 1)
        weights = (np.arange(first, first + chunk) < samples).astype(float)
        v, j = _smooth_chunk(
            x,
            parameters,
            jnp.asarray(indices),
            jnp.asarray(weights),
            key,
            full,
            lows,
            highs,
            widths,
            mode_indices,
        )
        value += np.asarray(v)
        jacobian += np.asarray(j)
    value /= samples
    jacobian /= samples
    return {
        "samples": samples,
        "seed": seed,
        "smoothing": smoothing,
        "smoothed": dict(zip(modes, map(float, value), strict=True)),
        "gradient": {
            mode: dict(zip(parameters, map(float, jacobian[m]), strict=True))
            for m, mode in enumerate(modes)
        },
    }
