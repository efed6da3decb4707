"""What a stored program is keyed by: the source of the packages, the processor, JAX's versions and flags, the compiler options, the arguments' structure and shapes."""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import re
from pathlib import Path
from typing import Any

import jax

#: Version of the file layout (part of every key).
_FORMAT = 3
#: The JAX stack whose versions are part of every key.
_STACK = ("jax", "jaxlib", "equinox", "diffrax", "optimistix", "lineax")
#: LAPACK's kernels are bound to the process when a program using them is lowered;
#: a stored program that calls them needs that done first (`_bind_lapack`).
_LAPACK = re.compile(r"custom_call @lapack_")

#: XLA's options for the programs compiled for a CPU, unless a function asks for
#: others (``cpu_options``). XLA's newer "fusion emitters" (its MLIR code
#: generation for fused loops) take a large share of the compile time of the
#: simulation and of its tangent, and the classic emitters run them about as fast
#: (docs/performance-history.md,
#: "XLA's classic emitters for the single-case programs"). The simulation's
#: results are the same bit for bit; derivatives move in their last bits (up to
#: 3e-15 relative), the rounding of another fusion. The Monte-Carlo batches and
#: the ground-test fit keep XLA's default (their modules say why).
CPU_COMPILER_OPTIONS: dict[str, Any] = {"xla_cpu_use_fusion_emitters": False}
#: ``cpu_options`` of a function that compiles with XLA's own defaults on a CPU too.
XLA_DEFAULTS: dict[str, Any] = {}


@functools.cache
def _bind_lapack() -> None:
    """Bind LAPACK's kernels in this process, as lowering any LAPACK call does
    (a stored program that calls LAPACK would crash without them)."""
    import jax.numpy as jnp

    jax.jit(jnp.linalg.qr).lower(jnp.zeros((1, 1)))


@functools.cache
def _package_digest(package: str) -> str:
    """sha256 of the source files of ``package`` (names and contents)."""
    spec = importlib.util.find_spec(package)
    digest = hashlib.sha256(package.encode())
    for location in (spec.submodule_search_locations or []) if spec else []:
        for path in sorted(Path(location).rglob("*.py")):
            digest.update(str(path.relative_to(location)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def _processor() -> str:
    """The CPU's model and instruction-set flags (Linux), which compiled CPU code
    depends on; empty where unknown."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        import platform

        return platform.processor()
    fields: dict[str, str] = {}
    for line in text.splitlines():
        name, _, value = line.partition(":")
        fields.setdefault(name.strip(), value.strip())
    return f"{fields.get('model name', '')}|{fields.get('flags', '')}"


@functools.cache
def _environment_text() -> str:
    from importlib.metadata import PackageNotFoundError, version

    versions = []
    for name in _STACK:
        try:
            versions.append(f"{name}={version(name)}")
        except PackageNotFoundError:
            versions.append(f"{name}=-")
    device = jax.local_devices()[0]
    return ";".join(
        [
            f"format={_FORMAT}",
            *versions,
            f"device={device.platform}:{device.device_kind}",
            f"client={device.client.platform_version}",
            f"processor={_processor() if device.platform == 'cpu' else ''}",
            f"x64={jax.config.jax_enable_x64}",  # type: ignore[attr-defined]
            f"xla_flags={os.environ.get('XLA_FLAGS', '')}",
        ]
    )


def compiler_options(cpu_options: dict[str, Any] | None = None) -> dict[str, Any]:
    """The XLA options a stored function compiles with on the default backend:
    ``cpu_options`` (default `CPU_COMPILER_OPTIONS`) on a CPU, none elsewhere."""
    if jax.default_backend() != "cpu":
        return {}
    return dict(CPU_COMPILER_OPTIONS if cpu_options is None else cpu_options)


def _stable_repr(leaf) -> str:
    """A static leaf as text that is the same in every process: a function or class
    by its qualified name (``repr`` would hold its address)."""
    import types

    if isinstance(leaf, types.FunctionType | types.BuiltinFunctionType | type):
        return f"<{type(leaf).__name__} {leaf.__module__}.{leaf.__qualname__}>"
    return repr(leaf)


def _abstract(leaf) -> tuple:
    return (tuple(leaf.shape), str(leaf.dtype), bool(getattr(leaf, "weak_type", False)))


def _process_text() -> str:
    """The device a process of a ``jax.distributed`` job runs on, for the key.

    Each process of such a job (`deployjax montecarlo --processes`) runs the stored
    programs on its one local device, whose id is its own (process 1's CPU is
    device 1), and an executable loads only onto the device id it was compiled for:
    each process keeps its own programs, which its successors in the next job load.
    Empty in a single process."""
    if jax.process_count() == 1:
        return ""
    return f"process device {jax.local_devices()[0].id} of {jax.device_count()}"


def _single_device(leaf) -> bool:
    if isinstance(leaf, jax.core.Tracer):
        return False
    sharding = getattr(leaf, "sharding", None)
    return sharding is None or len(sharding.device_set) == 1
