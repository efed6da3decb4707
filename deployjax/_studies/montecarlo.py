"""Monte-Carlo uncertainty studies: vmapped batches of dispersed deployments.

Sample i draws its parameters from the case's ``[[dispersions]]`` with the random key
``fold_in(fold_in(key(seed), i), j)`` for dispersion j, so its values depend only on
(seed, i, j): the results are the same whatever the batch size, the chunking or the
number of devices. Chunks of samples are vmapped through one compiled simulation and
sharded over the local devices along the sample axis (a 1-D ``jax.sharding.Mesh``)."""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .._engine.simulate import canonical_case, simulate_case
from .._engine.status import status_code
from .._model.case import Case
from .._model.paths import set_parameters
from .._runtime.keys import XLA_DEFAULTS
from .._runtime.store import stored_jit
from .draws import _draw, _physical_bounds
from .statistics import MonteCarloResult


# The batches compile with XLA's default options (its fusion emitters): the vmapped
# code runs 30% faster with them than with the store's `CPU_COMPILER_OPTIONS`
# (docs/performance-history.md).
@stored_jit(
    name="deployjax.monte_carlo_chunk",
    cpu_options=XLA_DEFAULTS,
    label="the Monte-Carlo batch",
)
def _run_chunk(indices, key_data, case, dispersions, lows, highs):
    """One chunk's draws and results; ``key_data`` is the raw data of the run's
    random key (``jax.random.key_data``: a stored executable takes plain arrays)."""
    key = jax.random.wrap_key_data(key_data)
    paths = [d.parameter for d in dispersions]

    def one(index):
        values = _draw(index, key, case, dispersions, lows, highs)
        sample = set_parameters(case, {p: values[j] for j, p in enumerate(paths)})
        result = simulate_case(sample, save_series=False)
        outputs: tuple = (
            values,
            status_code(result.status),
            result.deployment_time,
            result.min_tension,
            result.rate_at_end,
        )
        # The program of a case without [snatch] or [inflation] unchanged.
        if case.snatch is not None:
            outputs = (*outputs, result.snatch_load)
        if case.inflation is not None:
            outputs = (*outputs, result.opening_load)
        return outputs

    return jax.vmap(one)(indices)


def _run_samples(indices, key, case, dispersions, lows, highs):
    """One chunk's outputs, as host arrays."""
    out = _run_chunk(indices, key, case, dispersions, lows, highs)
    return [np.asarray(o) for o in jax.device_get(out)]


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


def _level_flight(case: Case) -> bool:
    """Whether the flight path is level in every sample (angle 0, not dispersed)."""
    dispersed = {d.parameter for d in case.dispersions}
    angle = float(case.flight.sin_flight_path_angle)
    return angle == 0.0 and "flight.flight_path_angle" not in dispersed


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
        elif d.parameter == "planet.gravity" and _level_flight(case):
            reason = (
                "the flight path is level (flight.flight_path_angle = 0, not "
                "dispersed): gravity enters the run as g sin(gamma) only"
            )
        else:
            continue
        unread.append((d.parameter, reason))
    return tuple(unread)


def _checked(case: Case, samples: int, chunk_size: int, system: str | None) -> Case:
    """The case `monte_carlo` runs (with ``system``), after checking its arguments
    and warning about each dispersion that changes no result."""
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
            stacklevel=3,
        )
    return case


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
    case = _checked(case, samples, chunk_size, system)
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
    extra = list(fields[5:])
    snatch_load = extra.pop(0) if case.snatch is not None else None
    opening_load = extra.pop(0) if case.inflation is not None else None
    max_snatch_load = case.constraints.max_snatch_load
    max_opening_load = case.constraints.max_opening_load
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
        opening_load=opening_load,
        max_opening_load=None if max_opening_load is None else float(max_opening_load),
        _timed_samples=timed_samples,
    )
