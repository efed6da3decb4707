"""Monte-Carlo uncertainty studies: vmapped batches of dispersed deployments.

Sample i draws its parameters from the case's ``[[dispersions]]`` with the random key
``fold_in(fold_in(key(seed), i), j)`` for dispersion j, so its values depend only on
(seed, i, j): the results are the same whatever the batch size, the chunking or the
number of devices. Chunks of samples are vmapped through one compiled simulation and
sharded over the local devices along the sample axis (a 1-D ``jax.sharding.Mesh``).
"""

from __future__ import annotations

import csv
import dataclasses
import math
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .._casefile.validate import physical_range
from .._engine.result import json_number
from .._engine.simulate import canonical_case, simulate_case
from .._engine.status import STATUS_NAMES, Status, status_code
from .._model.case import Case
from .._model.paths import get_parameter, set_parameters
from .._runtime.store import XLA_DEFAULTS, stored_jit
from .failure import (
    SMOOTHING,
    failure_modes,
    failure_rules,
    late_shortfall,
    slack_shortfall,
    smoothed_failures,
    snatch_shortfall,
    stall_shortfall,
)

__all__ = [
    "MonteCarloResult",
    "draw_samples",
    "failure_sensitivity",
    "monte_carlo",
    "wilson_interval",
]

_QUANTILES = {"p01": 0.01, "p05": 0.05, "p50": 0.50, "p95": 0.95, "p99": 0.99}


def wilson_interval(failures: int, samples: int, z: float = 1.959963984540054):
    """The Wilson score interval (lo, hi) of a binomial proportion (95 % by default);
    proper also when no failure (or no success) is seen."""
    if samples <= 0:
        return (0.0, 1.0)
    p = failures / samples
    denominator = 1.0 + z * z / samples
    centre = (p + z * z / (2 * samples)) / denominator
    half = (
        z
        * math.sqrt(p * (1 - p) / samples + z * z / (4 * samples * samples))
        / denominator
    )
    low = 0.0 if failures == 0 else max(0.0, centre - half)
    high = 1.0 if failures == samples else min(1.0, centre + half)
    return (low, high)


def _physical_bounds(case: Case) -> tuple[np.ndarray, np.ndarray]:
    """Each dispersed parameter's physical range (closed; open ends nudged inward)."""
    model = type(case.atmosphere).model
    lows, highs = [], []
    for d in case.dispersions:
        low, high = physical_range(d.parameter, model).closed()
        lows.append(low)
        highs.append(high)
    return np.array(lows), np.array(highs)


def _draw(index, key, case, dispersions, lows, highs):
    sample_key = jax.random.fold_in(key, index)
    values = []
    for j, dispersion in enumerate(dispersions):
        u = jax.random.uniform(jax.random.fold_in(sample_key, j), dtype=float)
        nominal = get_parameter(case, dispersion.parameter)
        values.append(dispersion.draw(u, nominal, lows[j], highs[j]))
    return jnp.stack(values)


@stored_jit(name="deployjax.draw_batch")
def _draw_batch(indices, key_data, case, dispersions, lows, highs):
    key = jax.random.wrap_key_data(key_data)
    return jax.vmap(lambda i: _draw(i, key, case, dispersions, lows, highs))(indices)


# The batches compile with XLA's default options (its fusion emitters): the vmapped
# code runs 30% faster with them than with the store's `CPU_COMPILER_OPTIONS`
# (docs/performance.md).
@stored_jit(name="deployjax.monte_carlo_chunk", cpu_options=XLA_DEFAULTS)
def _run_chunk(indices, key_data, case, dispersions, lows, highs):
    """One chunk's draws and results; ``key_data`` is the raw data of the run's
    random key (``jax.random.key_data``: a stored executable takes plain arrays)."""
    key = jax.random.wrap_key_data(key_data)
    paths = [d.parameter for d in dispersions]

    def one(index):
        values = _draw(index, key, case, dispersions, lows, highs)
        sample = set_parameters(case, {p: values[j] for j, p in enumerate(paths)})
        result = simulate_case(sample, save_series=False)
        outputs = (
            values,
            status_code(result.status),
            result.deployment_time,
            result.min_tension,
            result.rate_at_end,
        )
        if case.snatch is None:  # the program of a case without [snatch] unchanged
            return outputs
        return (*outputs, result.snatch_load)

    return jax.vmap(one)(indices)


def _run_samples(indices, key, case, dispersions, lows, highs):
    """One chunk's outputs, as host arrays."""
    out = _run_chunk(indices, key, case, dispersions, lows, highs)
    return [np.asarray(o) for o in jax.device_get(out)]


#: Samples per call of the compiled draws (`draw_samples`): one program per case
#: structure, whatever the number of samples asked for.
_DRAW_BLOCK = 1024


def draw_samples(case: Case, indices, seed: int = 0) -> dict[str, np.ndarray]:
    """The dispersed parameter values of the given sample indices, by path (what
    [`monte_carlo`][deployjax.monte_carlo] simulates for those samples). One
    compiled block of draws per case structure serves any number of indices."""
    if not case.dispersions:
        raise ValueError("the case has no [[dispersions]]")
    lows, highs = _physical_bounds(case)
    indices = np.asarray(indices)
    key_data = jax.random.key_data(jax.random.key(seed))
    base = canonical_case(case.without_study_settings())
    blocks = [np.empty((0, len(case.dispersions)))]
    for first in range(0, len(indices), _DRAW_BLOCK):
        block = indices[first : first + _DRAW_BLOCK]
        # Padded with its last index to the block's size (each draw depends on its
        # own index only).
        padded = np.pad(block, (0, _DRAW_BLOCK - len(block)), mode="edge")
        values = _draw_batch(
            jnp.asarray(padded), key_data, base, case.dispersions, lows, highs
        )
        blocks.append(np.asarray(values)[: len(block)])
    values = np.concatenate(blocks)
    return {d.parameter: values[:, j] for j, d in enumerate(case.dispersions)}


@dataclasses.dataclass(frozen=True)
class MonteCarloResult:
    """Per-sample results of a Monte-Carlo run and their statistics.

    Attributes:
        seed: the seed.
        system: the system simulated.
        parameters: the dispersed parameters' paths.
        values: (samples, parameters) the drawn values.
        status: (samples,) status codes ([`deployjax.Status`][deployjax.Status] values).
        deployment_time, min_tension, rate_at_end: (samples,) results (s, N, m/s).
        min_tension_required, max_deployment_time: the case's requirements.
        snatch_load: (samples,) the snatch loads (N; NaN where a sample did not
            reach line stretch), for a case with a ``[snatch]`` table; else None.
        max_snatch_load: the case's ``constraints.max_snatch_load`` (N): the
            ``snatch`` failure mode is counted when it is set; else None.
        wall_time: wall time of the whole run (s), getting the compiled
            simulation ready included.
        compile_time: the part of ``wall_time`` spent getting the compiled
            simulation ready (s): tracing and compiling it, or loading it from the
            store of compiled programs ([`deployjax.stored_jit`][deployjax.stored_jit]).
            Where the store is not used (several devices or processes), the first
            chunk's time, whose simulation it includes.
    """

    seed: int
    system: str
    parameters: tuple[str, ...]
    values: np.ndarray
    status: np.ndarray
    deployment_time: np.ndarray
    min_tension: np.ndarray
    rate_at_end: np.ndarray
    min_tension_required: float
    max_deployment_time: float
    wall_time: float
    compile_time: float
    snatch_load: np.ndarray | None = None
    max_snatch_load: float | None = None
    #: Samples simulated after ``compile_time`` (all of them, unless the first
    #: chunk carried the compilation).
    _timed_samples: int = dataclasses.field(default=-1, repr=False)

    @property
    def simulation_rate(self) -> float:
        """Samples simulated per second of simulation, compilation excluded
        (samples/s, this process's chunks and the gather included)."""
        timed = self.samples if self._timed_samples < 0 else self._timed_samples
        seconds = self.wall_time - self.compile_time
        return timed / seconds if timed > 0 and seconds > 0 else math.nan

    @property
    def samples(self) -> int:
        return int(self.status.shape[0])

    @property
    def modes(self) -> tuple[str, ...]:
        """The failure modes counted (`deployjax.failure_modes` of the case)."""
        return tuple(self.failures())

    def failures(self) -> dict[str, np.ndarray]:
        """Boolean per-sample failure indicators: ``slack`` (T_V below
        ``min_tension`` at some time of the run), ``stall``, ``late`` (time limit, or
        full stretch after ``max_deployment_time``), ``snatch`` (only with
        ``max_snatch_load``: a snatch load above it) and ``any`` (one
        of those, or a solver failure)."""
        snatch = None
        if self.max_snatch_load is not None and self.snatch_load is not None:
            snatch = snatch_shortfall(self.snatch_load, self.max_snatch_load)
        return failure_rules(
            self.status,
            slack_shortfall(self.min_tension, self.min_tension_required),
            late_shortfall(self.deployment_time, self.max_deployment_time),
            snatch,
        )

    def outcomes(self) -> dict[str, int]:
        """Counts of samples by status."""
        return {
            name: int(np.sum(self.status == code))
            for code, name in enumerate(STATUS_NAMES)
        }

    def failure_probability(self) -> dict[str, dict]:
        """``{mode: {estimate, failures, ci95: [lo, hi]}}`` (Wilson intervals)."""
        out = {}
        for mode, failed in self.failures().items():
            k = int(np.sum(failed))
            out[mode] = {
                "estimate": k / self.samples,
                "failures": k,
                "ci95": list(wilson_interval(k, self.samples)),
            }
        return out

    def quantile_samples(self) -> dict[str, np.ndarray]:
        """The samples each quantile is taken over (boolean, per result):
        ``min_tension`` over every sample (the lowest T_V until the run ended, a
        stall's included), ``deployment_time``, ``rate_at_end`` and (with a
        ``[snatch]`` table) ``snatch_load`` over those that reached full stretch (a
        stalled or failed run has no deployment time; a run short of line stretch
        snatches nothing); a non-finite value is never counted."""
        full = self.status == int(status_code(Status.full_stretch))
        counted = {
            "min_tension": np.isfinite(self.min_tension),
            "deployment_time": full & np.isfinite(self.deployment_time),
            "rate_at_end": full & np.isfinite(self.rate_at_end),
        }
        if self.snatch_load is not None:
            counted["snatch_load"] = full & np.isfinite(self.snatch_load)
        return counted

    def quantiles(self) -> dict[str, dict[str, float | None]]:
        """p01 ... p99 of ``min_tension``, ``deployment_time``, ``rate_at_end`` (and
        ``snatch_load`` with a ``[snatch]`` table) over the samples of
        [`quantile_samples`][deployjax.MonteCarloResult.quantile_samples]; ``None``
        where there are none (e.g. every sample stalled)."""
        out = {}
        for name, counted in self.quantile_samples().items():
            values = getattr(self, name)[counted]
            out[name] = {
                key: float(np.quantile(values, q)) if values.size else None
                for key, q in _QUANTILES.items()
            }
        return out

    def worst(self, count: int = 5) -> list[dict]:
        """The samples with the lowest tension margin (failed samples first)."""
        failed = self.failures()["any"]
        order = np.lexsort((self.min_tension - self.min_tension_required, ~failed))
        return [self.sample(int(i)) for i in order[:count]]

    def sample(self, index: int) -> dict:
        """One sample's parameters and results (``snatch_load`` with a
        ``[snatch]`` table)."""
        out = {
            "index": index,
            "parameters": {
                p: float(self.values[index, j]) for j, p in enumerate(self.parameters)
            },
            "status": STATUS_NAMES[int(self.status[index])],
            "deployment_time": json_number(float(self.deployment_time[index])),
            "min_tension": json_number(float(self.min_tension[index])),
            "rate_at_end": json_number(float(self.rate_at_end[index])),
        }
        if self.snatch_load is not None:
            out["snatch_load"] = json_number(float(self.snatch_load[index]))
        return out

    def text(self, case_name: str) -> str:
        """The run's statistics for a person (``montecarlo``): outcomes, failure
        probabilities with their 95 % Wilson intervals, quantiles, the rate."""
        result = self
        out = self.to_json()
        lines: list[str] = []
        lines.append(f"case:      {case_name}")
        lines.append(
            f"system:    {result.system}   samples: {result.samples}   seed: {result.seed}"
        )
        lines.append(
            "outcomes:  " + ", ".join(f"{k} {v}" for k, v in out["outcomes"].items())
        )
        lines.append("failure probability (95 % Wilson interval):")
        if result.max_snatch_load is not None:
            lines.append(
                f"  (snatch: snatch load above {result.max_snatch_load:.6g} N)"
            )
        for mode, p in out["failure_probability"].items():
            lo, hi = p["ci95"]
            lines.append(
                f"  {mode:<6} {p['estimate']:.4g}  [{lo:.4g}, {hi:.4g}]  "
                f"({p['failures']} of {result.samples})"
            )
        lines.append(
            "quantiles         "
            + "".join(f"{k:>12}" for k in ("p01", "p05", "p50", "p95", "p99"))
            + "   of samples"
        )
        for name, q in out["quantiles"].items():
            cells = "".join(
                f"{v:>12.5g}" if v is not None else f"{'-':>12}" for v in q.values()
            )
            counted = out["quantile_samples"][name]
            which = "all" if counted == result.samples else f"{counted}"
            lines.append(f"  {name:<16}{cells}   {which}")
        if out["quantile_samples"]["deployment_time"] < result.samples:
            which = (
                "deployment time and rate at the end"
                if result.snatch_load is None
                else "deployment time, rate at the end and snatch load"
            )
            lines.append(f"  ({which}: over the samples that reached full stretch)")
        rate = out["simulation_rate"]
        lines.append(
            f"simulation rate: {'-' if rate is None else f'{rate:.4g}'} samples/s "
            "(compilation excluded); "
            f"wall time {result.wall_time:.1f} s, of which compiling or loading the "
            f"simulation {result.compile_time:.1f} s"
        )
        return "\n".join(lines)

    def to_json(self) -> dict:
        """The ``deployjax montecarlo --json`` object."""
        return {
            "samples": self.samples,
            "seed": self.seed,
            "system": self.system,
            "parameters": list(self.parameters),
            "outcomes": self.outcomes(),
            "failure_probability": self.failure_probability(),
            "quantiles": self.quantiles(),
            "quantile_samples": {
                name: int(np.sum(counted))
                for name, counted in self.quantile_samples().items()
            },
            "worst": self.worst(),
            "simulation_rate": json_number(self.simulation_rate),
            "wall_time": self.wall_time,
            "compile_time": self.compile_time,
        }

    def write_csv(self, path: str | Path) -> None:
        """One row per sample: ``index``, each dispersed parameter by its path,
        ``status``, ``deployment_time``, ``min_tension``, ``rate_at_end`` and, with a
        ``[snatch]`` table, ``snatch_load`` (``nan`` short of full stretch)."""
        snatch = [] if self.snatch_load is None else ["snatch_load"]
        with open(path, "w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f)
            writer.writerow(
                ["index", *self.parameters, "status", "deployment_time"]
                + ["min_tension", "rate_at_end", *snatch]
            )
            for i in range(self.samples):
                writer.writerow(
                    [i, *(repr(float(v)) for v in self.values[i])]
                    + [STATUS_NAMES[int(self.status[i])]]
                    + [
                        repr(float(self.deployment_time[i])),
                        repr(float(self.min_tension[i])),
                        repr(float(self.rate_at_end[i])),
                    ]
                    + (
                        []
                        if self.snatch_load is None
                        else [repr(float(self.snatch_load[i]))]
                    )
                )


def _gather(outputs, samples: int, chunk: int, processes: int) -> list[np.ndarray]:
    """Every process's chunks, in sample order, on every process (exact: the
    per-sample results themselves are exchanged, by ``process_allgather``)."""
    if processes == 1:
        return [np.concatenate(parts)[:samples] for parts in zip(*outputs, strict=True)]
    from jax.experimental import multihost_utils

    total = -(-samples // chunk)
    rounds = -(-total // processes)  # chunks per process, the last ones padded
    local = []
    for parts in zip(*outputs, strict=True):
        stacked = np.stack(parts) if parts else None
        padded = np.zeros((rounds, *parts[0].shape), parts[0].dtype)
        padded[: len(parts)] = stacked
        local.append(padded)
    from .._runtime.distributed import stdout_to_stderr

    with stdout_to_stderr():  # gloo's messages
        gathered = multihost_utils.process_allgather(local)  # (processes, rounds, ...)
    ordered = []
    for array in gathered:
        array = np.asarray(array)
        # chunk k was run by process k % P as its (k // P)-th chunk
        chunks = [array[k % processes, k // processes] for k in range(total)]
        ordered.append(np.concatenate(chunks)[:samples])
    return ordered


class DispersionWarning(UserWarning):
    """A dispersion whose draws cannot change the Monte-Carlo results (see
    [`unread_dispersions`][deployjax.unread_dispersions])."""


def unread_dispersions(case: Case) -> tuple[tuple[str, str], ...]:
    """The dispersed parameters that the run of ``case`` (its system) does not read,
    each with the reason: another system's table, a mortar dimension that only the
    reaction load uses, or the altitude in a constant atmosphere. Their draws
    change no result; [`monte_carlo`][deployjax.monte_carlo] warns about each
    ([`DispersionWarning`][deployjax.DispersionWarning])."""
    from .._model.systems import other_system_tables

    system = case.system
    unread = []
    for d in case.dispersions:
        table = d.parameter.split(".")[0]
        if table in other_system_tables(system):
            reason = f"the {system.kind} system does not read [{table}]"
        elif d.parameter in system.reaction_load_only:
            reason = (
                "only the reaction load (eq. (9)) reads it, and no failure mode "
                "counts the reaction load"
            )
        elif d.parameter == "flight.altitude" and type(case.atmosphere).model == (
            "constant"
        ):
            reason = "the atmosphere is constant: the altitude changes nothing"
        else:
            continue
        unread.append((d.parameter, reason))
    return tuple(unread)


def monte_carlo(
    case: Case,
    samples: int,
    *,
    seed: int = 0,
    system: str | None = None,
    chunk_size: int = 1024,
    devices=None,
    callback: Callable[[int, int], None] | None = None,
) -> MonteCarloResult:
    """Simulate ``samples`` dispersed copies of ``case``.

    Args:
        case: a case with ``[[dispersions]]``.
        samples: the number of samples (>= 1).
        seed: the random seed; sample i depends only on (seed, i).
        system: the system to simulate (default ``case.deployment.system``).
        chunk_size: samples per compiled batch (rounded up to a multiple of the
            number of devices); memory grows with it (the solver state of every
            sample in the chunk, a few hundred numbers each). A run of fewer
            samples pads its one batch: runs of any size share the compiled
            program of a case.
        devices: the devices to shard each chunk over (default: all local
            devices, ``jax.local_devices()``).
        callback: called with (samples done by this process, samples) after each
            chunk.

    Under ``jax.distributed`` (several processes, e.g. one per host), process p runs
    chunks p, p + P, ... on its own local devices, and the per-sample results are
    gathered on every process (``process_allgather``), so the result is the same
    as one process's. On CPU the processes need the gloo collectives
    (``jax.config.update("jax_cpu_collectives_implementation", "gloo")`` before
    ``jax.distributed.initialize``; the command line does this).
    """
    if samples < 1:
        raise ValueError(f"samples must be >= 1, got {samples}")
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    if system is not None:
        case = case.with_system(system)
    if not case.dispersions:
        raise ValueError("the case has no [[dispersions]] to draw from")
    for path, reason in unread_dispersions(case):
        warnings.warn(
            f"dispersion of {path} changes no result: {reason}",
            DispersionWarning,
            stacklevel=2,
        )
    devices = list(jax.local_devices() if devices is None else devices)
    chunk = -(-chunk_size // len(devices)) * len(devices)
    mesh = Mesh(np.array(devices), ("samples",))
    sharding = NamedSharding(mesh, PartitionSpec("samples"))
    lows, highs = _physical_bounds(case)
    key = jax.random.key_data(jax.random.key(seed))
    base = canonical_case(case.without_study_settings())
    # Several processes (jax.distributed): process p runs chunks p, p + P, ...
    processes, process = jax.process_count(), jax.process_index()
    chunks = range(process, -(-samples // chunk), processes)

    def chunk_indices(k):
        first = k * chunk
        indices = np.minimum(np.arange(first, first + chunk), samples - 1)  # padded
        return jax.device_put(jnp.asarray(indices), sharding)

    arguments = (key, base, case.dispersions, lows, highs)
    start = time.perf_counter()
    # Get the compiled chunk ready first, so that its time is not counted as
    # simulation (the store's executable, or compiled now).
    prepared = _run_chunk.precompile(chunk_indices(0), *arguments, wait=True)
    compile_time = time.perf_counter() - start if prepared else 0.0
    timed_samples = -1
    outputs = []
    done = 0
    for k in chunks:
        outputs.append(_run_samples(chunk_indices(k), *arguments))
        done += min(chunk, samples - k * chunk)
        if not prepared and timed_samples < 0:  # the first chunk compiled
            compile_time = time.perf_counter() - start
            timed_samples = max(samples - min(chunk, samples) * processes, 0)
        if callback is not None:
            callback(done, samples)
    if not outputs:  # more processes than chunks: chunk 0 gives the shapes only
        outputs.append(_run_samples(chunk_indices(0), *arguments))
    fields = _gather(outputs, samples, chunk, processes)
    elapsed = time.perf_counter() - start
    values, status, deployment_time, min_tension, rate_at_end = fields[:5]
    snatch_load = fields[5] if case.snatch is not None else None
    max_snatch_load = case.constraints.max_snatch_load
    return MonteCarloResult(
        seed=seed,
        system=case.deployment.system,
        parameters=tuple(d.parameter for d in case.dispersions),
        values=values,
        status=status.astype(np.int64),
        deployment_time=deployment_time,
        min_tension=min_tension,
        rate_at_end=rate_at_end,
        min_tension_required=float(case.constraints.min_tension),
        max_deployment_time=float(case.constraints.max_deployment_time),
        wall_time=elapsed,
        compile_time=compile_time,
        snatch_load=snatch_load,
        max_snatch_load=None if max_snatch_load is None else float(max_snatch_load),
        _timed_samples=timed_samples,
    )


def _smooth_failure(result, case, smoothing):
    """The smoothed failure indicators (`deployjax._studies.failure.smoothed_failures`) of
    one sample, stacked in the order of `failure_modes(case)`; widths
    ``smoothing``."""
    constraints = case.constraints
    snatch = None
    if constraints.max_snatch_load is not None:
        snatch = snatch_shortfall(result.snatch_load, constraints.max_snatch_load)
    smoothed = smoothed_failures(
        slack_shortfall(result.min_tension, constraints.min_tension),
        stall_shortfall(result.deployed_length, case.parachute.total_length),
        late_shortfall(result.deployment_time, constraints.max_deployment_time),
        smoothing,
        snatch,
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


@stored_jit(name="deployjax.smooth_chunk", cpu_options=XLA_DEFAULTS)
def _smooth_chunk(
    x, paths, indices, weights, key_data, case, lows, highs, smoothing, modes
):
    """The chunk's sums and their Jacobian in x, by forward mode (one tangent per
    parameter, batched with the samples): for the few parameters of a design or a
    sensitivity study it compiles in half the time of reverse mode and runs about
    five times faster (measured: 15 s and 9 ms against 30 s and 51 ms for one
    parameter and 256 draws), with the same values."""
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
    if "snatch" not in known:  # a case without the mode: its width means nothing
        smoothing.pop("snatch", None)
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
