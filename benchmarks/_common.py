"""Helpers shared by the sections of ``benchmarks/run.py``: spreads of repeated
measurements, timing, the machine's description, child processes and cases, the
quick mode's caches, and the one accessor of deployjax's private names
(:func:`_private`)."""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib
import importlib.util
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from importlib import resources
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
#: The runner: the worker processes are subprocesses of it (``--worker``).
RUNNER = HERE / "run.py"

#: The issue's targets (2-core CPU machine; goals, not timed tests).
TARGETS = {
    "cold_simulate_s": 4.0,
    "warm_simulate_s": 1.5,
    "throughput_1e5_per_s": 1.0e5,
    "scipy_ratio": 300.0,
    "gradient_ratio": 3.0,
    "trade_cold_s": 30.0,
    "memory_1e6_gib": 2.0,
}


def log(message: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


def spread(values) -> dict:
    """Median, quartiles, min, max and count of a list of numbers."""
    values = [float(v) for v in values]
    if not values:
        return {"median": None, "repeats": 0}
    a = np.asarray(values)
    return {
        "median": float(np.median(a)),
        "min": float(a.min()),
        "max": float(a.max()),
        "q1": float(np.quantile(a, 0.25)),
        "q3": float(np.quantile(a, 0.75)),
        "repeats": len(values),
        **({"values": values} if len(values) <= 100 else {}),
    }


def ratio_spread(numerators, denominators) -> dict:
    """The ratio of the medians of paired (interleaved) measurements, with the
    quartiles and extremes of the pairwise ratios as its spread."""
    out = spread([a / b for a, b in zip(numerators, denominators, strict=True)])
    out["median_of_pairwise"] = out["median"]
    out["median"] = float(np.median(numerators) / np.median(denominators))
    out["definition"] = (
        "median: median(numerator) / median(denominator); min, max, q1, q3: of "
        "the pairwise ratios of interleaved measurements"
    )
    return out


def timed(fn, repeats: int) -> list[float]:
    import jax

    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - start)
    return times


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info() -> dict:
    import diffrax
    import equinox
    import jax
    import jaxlib
    import scipy

    device = jax.devices()[0]
    info = {
        "cpu_model": cpu_model(),
        "cores": os.cpu_count(),
        "cores_available": len(os.sched_getaffinity(0))
        if hasattr(os, "sched_getaffinity")
        else os.cpu_count(),
        "memory_gib": None,
        "platform": device.platform,
        "device_kind": device.device_kind,
        "devices": len(jax.devices()),
        "jax": jax.__version__,
        "jaxlib": jaxlib.__version__,
        "diffrax": diffrax.__version__,
        "equinox": equinox.__version__,
        "scipy": scipy.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "load_average_at_start": list(os.getloadavg()),
    }
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                info["memory_gib"] = round(int(line.split()[1]) / 2**20, 1)
    except OSError:
        pass
    return info


def device_key(info: dict) -> str:
    if info["platform"] == "cpu":
        return f"cpu: {info['cpu_model']}"
    return f"{info['platform']}: {info['device_kind']}"


def deployjax_command(ctx=None) -> list[str]:
    """The installed ``deployjax`` command; in a quick run (``ctx.quick``), or where
    none is installed, this interpreter's ``python -m deployjax`` (the deployjax
    that this process imports, whatever an installed script points at)."""
    exe = None if ctx is not None and ctx.quick else shutil.which("deployjax")
    return [exe] if exe else [sys.executable, "-m", "deployjax"]


#: Said of the figures that a quick run takes with the caches it inherits.
QUICK_CACHE_NOTE = (
    "quick run: with the cache this process inherits (warm), not an empty one"
)


@contextlib.contextmanager
def empty_cache(ctx):
    """The environment changes of a child that should start with an empty
    compilation cache: a new temporary ``DEPLOYJAX_CACHE_DIR`` (removed after).
    In a quick run none: the child inherits this process's cache, warm after the
    first run, so that a quick run compiles nothing it compiled before."""
    if ctx.quick:
        yield {}
        return
    with tempfile.TemporaryDirectory() as directory:
        yield {"DEPLOYJAX_CACHE_DIR": directory, "DEPLOYJAX_NO_CACHE": None}


def run_process(argv, env_changes=None, timeout=1800) -> dict:
    """Run a command, measuring its wall time and its own peak resident memory
    (``os.wait4``: the rusage of that child alone)."""
    env = dict(os.environ)
    for key, value in (env_changes or {}).items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        start = time.perf_counter()
        process = subprocess.Popen(argv, stdout=out, stderr=err, env=env, cwd=ROOT)
        deadline = start + timeout
        status = rusage = None
        while True:
            pid, status, rusage = os.wait4(process.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() > deadline:
                process.kill()
                pid, status, rusage = os.wait4(process.pid, 0)
                break
            time.sleep(0.01)
        wall = time.perf_counter() - start
        process.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read().decode(), err.read().decode()
    return {
        "wall_s": wall,
        "returncode": process.returncode,
        "max_rss_bytes": rusage.ru_maxrss * 1024,  # kilobytes on Linux
        "stdout": stdout,
        "stderr_tail": stderr[-2000:],
    }


def parse_json(text: str):
    try:
        return json.loads(text)
    except ValueError:
        return None


@functools.cache
def source_digest(module: str) -> str:
    """A digest of the source that the programs of :func:`jitted` of the benchmark
    ``module`` depend on: that module's, ``gradient.py`` (the optimizer's
    objective), ``_common.py`` and optimize's (the store's key holds deployjax's
    own)."""
    digest = hashlib.sha256()
    spec = importlib.util.find_spec("optimize")
    paths = [HERE / f"{name}.py" for name in sorted({module, "gradient", "_common"})]
    for folder in (spec.submodule_search_locations or []) if spec else []:
        paths += sorted(Path(folder).rglob("*.py"))
    for path in paths:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def jitted(ctx, fn, name: str, jit=None):
    """``jit(fn)`` (default ``jax.jit``): one of the benchmark's own programs,
    ``name`` ``"MODULE.what"``. In a quick run a `deployjax.stored_jit` of it
    instead, named by ``name`` and :func:`source_digest`: a later quick run loads
    the program from the store instead of tracing and compiling it again (its
    first call's time is then a load)."""
    import jax

    if not ctx.quick:
        return (jit or jax.jit)(fn)
    import deployjax as dj

    module = name.split(".")[0]
    return dj.stored_jit(fn, name=f"benchmarks.{name}.{source_digest(module)}")


def dispersed_case():
    import deployjax as dj

    with resources.as_file(
        resources.files("deployjax") / "cases" / "dispersed.toml"
    ) as path:
        return dj.load_case(path)


def with_max_steps(case, max_steps: int):
    import deployjax as dj

    data = dj.case_to_dict(case)
    data.setdefault("simulation", {})["max_steps"] = int(max_steps)
    return dj.case_from_dict(data)
