"""deployjax benchmarks: speed and scale, side by side with the classic approach.

Run from the repository root::

    python benchmarks/run.py            # everything (about 11 min on a 2-core CPU)
    python benchmarks/run.py --quick    # small sizes, few repeats (a few minutes)
    python benchmarks/run.py --skip memory --skip end_to_end

Prints a table (measured, target, met?) and writes ``benchmarks/results.json``,
keeping one entry per device ("cpu: <model>", "gpu: <card>"): a run replaces only
its own device's entry, so a GPU run lands beside the CPU ones. Every figure is a
median with its spread (min, max, quartiles) and the number of repeats. Timings
on a shared machine are noisy; ratios measured in one run are what count.

Sections (names for ``--skip``): latency, cold_start, throughput, scipy, gradient,
end_to_end, memory, flops, levers. Nothing here needs a GPU; on one, JAX uses it.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
from importlib import resources
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SECTIONS = (
    "latency",
    "cold_start",
    "throughput",
    "scipy",
    "gradient",
    "end_to_end",
    "memory",
    "flops",
    "levers",
)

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


# --------------------------------------------------------------------------- utils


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


def deployjax_command() -> list[str]:
    exe = shutil.which("deployjax")
    return [exe] if exe else [sys.executable, "-m", "deployjax"]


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


# ------------------------------------------------------------------- the sections


def section_latency(ctx) -> dict:
    """Single deployment latency of ``simulate`` after compilation."""
    import jax

    import deployjax as dj

    case = dj.default_case()
    repeats = 20 if ctx.quick else 100
    start = time.perf_counter()
    result = jax.block_until_ready(dj.simulate(case))
    first = time.perf_counter() - start
    full = timed(lambda: dj.simulate(case), repeats)
    jax.block_until_ready(dj.simulate(case, save_series=False))
    lean = timed(lambda: dj.simulate(case, save_series=False), repeats)
    return {
        "case": "default (mortar)",
        "first_call_s": first,
        "simulate_s": spread(full),
        "simulate_no_series_s": spread(lean),
        "accepted_steps": int(result.num_steps),
        "status": dj.status_name(result.status),
    }


_BREAKDOWN = r"""
import json, time
t0 = time.perf_counter()
import jax
t1 = time.perf_counter()
import deployjax as dj
t2 = time.perf_counter()
from deployjax import _cli
_cli._parser()
t3 = time.perf_counter()
from deployjax._simulate import _simulate_jit, canonical_case
case = canonical_case(dj.default_case())
kwargs = dict(save_series=True, dynamics=dj.FlightDynamics(), sample_times=None,
              adjoint=dj.REVERSE_MODE)
lowered = _simulate_jit.plain.lower(case, **kwargs)  # the trace the store saves
t4 = time.perf_counter()
compiled = lowered.compile()
t5 = time.perf_counter()
result = jax.block_until_ready(compiled(case, **kwargs))
t6 = time.perf_counter()
_cli._result_json(result)
t7 = time.perf_counter()
print(json.dumps({"import_jax": t1 - t0, "import_deployjax": t2 - t1,
    "build_parser_and_plugins": t3 - t2, "trace_and_lower": t4 - t3,
    "compile": t5 - t4, "run": t6 - t5, "to_json": t7 - t6}))
"""


def section_cold_start(ctx) -> dict:
    """Wall time of ``deployjax simulate --json`` from a fresh process: an empty
    compilation cache (cold), the same cache again (warm) and the cache off."""
    command = [*deployjax_command(), "simulate", "--json"]
    repeats = 1 if ctx.quick else 3
    run_process([sys.executable, "-c", "import deployjax"])  # warm the file cache
    cold, warm, off, failures = [], [], [], []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as directory:
            env = {"DEPLOYJAX_CACHE_DIR": directory, "DEPLOYJAX_NO_CACHE": None}
            for bucket in (cold, warm):
                done = run_process(command, env)
                if done["returncode"] != 0 or parse_json(done["stdout"]) is None:
                    failures.append(done["stderr_tail"])
                bucket.append(done["wall_s"])
        done = run_process(command, {"DEPLOYJAX_NO_CACHE": "1"})
        if done["returncode"] != 0:
            failures.append(done["stderr_tail"])
        off.append(done["wall_s"])
    stages = []
    for _ in range(repeats):
        done = run_process(
            [sys.executable, "-c", _BREAKDOWN], {"DEPLOYJAX_NO_CACHE": "1"}
        )
        parsed = parse_json(done["stdout"].strip().splitlines()[-1] or "null")
        if parsed:
            stages.append(parsed)
        else:
            failures.append(done["stderr_tail"])
    breakdown = {
        key: spread([s[key] for s in stages]) for key in (stages[0] if stages else {})
    }
    import_only = [
        run_process([sys.executable, "-c", "import deployjax"])["wall_s"]
        for _ in range(repeats)
    ]
    return {
        "command": " ".join(["deployjax", "simulate", "--json"]),
        "cold_s": spread(cold),
        "warm_cache_s": spread(warm),
        "no_cache_s": spread(off),
        "breakdown_no_cache_s": breakdown,
        "python_import_deployjax_process_s": spread(import_only),
        "failures": failures,
    }


def section_throughput(ctx) -> dict:
    """Deployments per second of ``monte_carlo`` (vmapped chunks of 1024, default
    tolerance) on the dispersed default case, after compilation."""
    import jax

    import deployjax as dj

    case = dispersed_case()
    sizes = (1000, 10000) if ctx.quick else (1000, 10000, 100000)
    repeats = 2 if ctx.quick else 3
    out = {
        "case": "deployjax/cases/dispersed.toml (mortar, 5 dispersions)",
        "chunk_size": 1024,
        "devices": [str(d) for d in jax.local_devices()],
        "rtol": float(case.simulation.rtol),
        "atol": float(case.simulation.atol),
        "max_steps": int(case.simulation.max_steps),
        "sizes": {},
    }
    for n in sizes:
        start = time.perf_counter()
        warm = dj.monte_carlo(case, min(n, 1024), seed=99)
        first = time.perf_counter() - start
        rates, outcomes = [], None
        for rep in range(repeats):
            start = time.perf_counter()
            result = dj.monte_carlo(case, n, seed=rep + 1)
            rates.append(n / (time.perf_counter() - start))
            outcomes = result.outcomes()
        out["sizes"][str(n)] = {
            "samples": n,
            "throughput_per_s": spread(rates),
            "first_chunk_call_s": first,
            "first_chunk_compile_s": warm.compile_time,
            "outcomes_last_repeat": outcomes,
        }
        log(f"  throughput n={n}: {np.median(rates):.0f}/s")
    if jax.devices()[0].platform == "cpu":
        # XLA runs one computation's thunks on a thread pool as large as the
        # process's CPUs; for these small kernels pinned processes do better.
        n = 20000 if ctx.quick else 100000
        out["local_processes_samples"] = n
        out["local_processes"] = {}
        for count in sorted({1, len(os.sched_getaffinity(0))}):
            entry = run_local_processes(count, n, repeats)
            out["local_processes"][str(count)] = entry
            rate = _get(entry, "throughput_per_s", "median")
            log(f"  {count} pinned process(es), n={n}: {rate or 0:.0f}/s")
    return out


def _sample_dicts(case, count: int, seed: int = 0):
    """Case-file dicts of samples 0 .. count - 1 (what monte_carlo simulates)."""
    import deployjax as dj

    values = dj.draw_samples(case, np.arange(count), seed=seed)
    plain = case.without_study_settings()
    return [
        dj.case_to_dict(
            dj.set_parameters(plain, {p: float(v[i]) for p, v in values.items()})
        )
        for i in range(count)
    ]


def _errors(results, tight) -> dict:
    t = np.array([r["deployment_time"] for r in results])
    tension = np.array([r["min_tension"] for r in results])
    t_ref = np.array([r["deployment_time"] for r in tight])
    tension_ref = np.array([r["min_tension"] for r in tight])
    time_error = np.abs(t - t_ref) / np.abs(t_ref)
    tension_error = np.abs(tension - tension_ref)
    same = [a["status"] == b["status"] for a, b in zip(results, tight, strict=True)]
    return {
        "deployment_time_rel": {
            "median": float(np.median(time_error)),
            "p95": float(np.quantile(time_error, 0.95)),
            "max": float(time_error.max()),
        },
        "min_tension_abs_N": {
            "median": float(np.median(tension_error)),
            "p95": float(np.quantile(tension_error, 0.95)),
            "max": float(tension_error.max()),
        },
        "status_agreement": float(np.mean(same)),
    }


def section_scipy(ctx) -> dict:
    """The classic loop (solve_ivp per sample) at deployjax's accuracy."""
    import classic

    import deployjax as dj
    from deployjax import STATUS_NAMES

    case = dispersed_case()
    n_accuracy = 50 if ctx.quick else 200
    n_timing = 60 if ctx.quick else 300
    repeats = 2 if ctx.quick else 3
    dicts = _sample_dicts(case, max(n_accuracy, n_timing))
    accuracy_dicts = dicts[:n_accuracy]

    # A tight reference: DOP853 at rtol 1e-12 with the reference's own minimum scan.
    start = time.perf_counter()
    tight = [
        classic.reference_simulate(d, rtol=1e-12, atol=1e-12) for d in accuracy_dicts
    ]
    tight_time = time.perf_counter() - start

    # deployjax at its default tolerance, on the same samples (sample i of seed 0).
    mc = dj.monte_carlo(case, 1024, seed=0)
    ours = [
        {
            "status": STATUS_NAMES[int(mc.status[i])],
            "deployment_time": float(mc.deployment_time[i]),
            "min_tension": float(mc.min_tension[i]),
        }
        for i in range(n_accuracy)
    ]
    deployjax_errors = _errors(ours, tight)

    rtols = (1e-5, 3e-6, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8, 3e-9, 1e-9, 3e-10, 1e-10)
    sweep, chosen = {}, {}
    for method in ("RK45", "DOP853"):
        sweep[method] = {}
        for rtol in rtols:
            results = [
                classic.classic_simulate(d, rtol, rtol, method) for d in accuracy_dicts
            ]
            errors = _errors(results, tight)
            sweep[method][repr(rtol)] = errors
            matched = (
                errors["deployment_time_rel"]["p95"]
                <= deployjax_errors["deployment_time_rel"]["p95"]
                and errors["min_tension_abs_N"]["p95"]
                <= deployjax_errors["min_tension_abs_N"]["p95"]
                and errors["status_agreement"] == 1.0
            )
            if matched and method not in chosen:
                chosen[method] = rtol
        chosen.setdefault(method, rtols[-1])

    timing_dicts = dicts[:n_timing]
    timings = {}
    for method, rtol in chosen.items():
        for key in classic.TIMERS:
            classic.TIMERS[key] = 0.0
        rates, steps = [], 0
        for _ in range(repeats):
            start = time.perf_counter()
            results = [
                classic.classic_simulate(d, rtol, rtol, method) for d in timing_dicts
            ]
            rates.append(n_timing / (time.perf_counter() - start))
            steps = float(np.mean([r["steps"] for r in results]))
        total = sum(classic.TIMERS.values())
        timings[method] = {
            "rtol": rtol,
            "atol": rtol,
            "throughput_per_s": spread(rates),
            "accepted_steps_per_sample": steps,
            "share_in_solve_ivp": classic.TIMERS["solve_ivp"] / total,
            "share_in_min_tension": classic.TIMERS["tension"] / total,
        }
        # The reference as written (T_V scanned on a grid of TENSION_GRID points).
        start = time.perf_counter()
        for d in timing_dicts:
            classic.reference_simulate(d, rtol=rtol, atol=rtol, method=method)
        timings[method]["reference_simulate_per_s"] = n_timing / (
            time.perf_counter() - start
        )
    best = max(timings, key=lambda m: timings[m]["throughput_per_s"]["median"])
    return {
        "samples_accuracy": n_accuracy,
        "samples_timing": n_timing,
        "tight_reference": "tests/reference.py reference_simulate, DOP853 rtol=atol=1e-12",
        "tight_reference_s_per_sample": tight_time / n_accuracy,
        "deployjax_default_errors": deployjax_errors,
        "deployjax_tolerance": {
            "rtol": float(case.simulation.rtol),
            "atol": float(case.simulation.atol),
        },
        "matching_rule": "loosest rtol (atol = rtol) whose p95 errors in deployment "
        "time and minimum tension are <= deployjax's, with every status equal",
        "sweep_errors": sweep,
        "matched_rtol": chosen,
        "matched_errors": {m: sweep[m][repr(r)] for m, r in chosen.items()},
        "timing": timings,
        "best_method": best,
        "throughput_per_s": timings[best]["throughput_per_s"],
        "reference_tension_grid": classic.reference.TENSION_GRID,
    }


def _gradient_problem(case, adjoint_reverse, adjoint_forward):
    """The optimizer's scalar objective + penalty (the augmented Lagrangian with
    unit multipliers and penalty, every constraint term active) as a function of
    the mortar's ejection velocity, and the optimizer's (objective, margins)."""
    import jax.numpy as jnp

    import deployjax as dj
    from optimize import CONSTRAINTS, constraint_margins, objective

    path = "mortar.ejection_velocity"
    constraints = case.constraints
    pack_weight = (case.parachute.total_mass + case.bag.mass) * dj.STANDARD_GRAVITY
    max_time = float(constraints.max_deployment_time)
    scales = jnp.array(
        [
            max(float(pack_weight), abs(float(constraints.min_tension)), 1.0),
            max(float(case.parachute.total_length) / max_time, 1.0),
            max_time,
            float(constraints.max_reaction_load),
        ]
    )
    multipliers, penalty = jnp.ones(4), 1.0

    def outputs(v, adjoint):
        designed = dj.set_parameters(case, {path: v})
        margins = constraint_margins(designed, adjoint=adjoint)
        return jnp.stack([objective(designed), *(margins[c] for c in CONSTRAINTS)])

    def lagrangian(v, adjoint=adjoint_reverse):
        out = outputs(v, adjoint)
        shifted = jnp.maximum(0.0, multipliers - penalty * out[1:] / scales)
        return out[0] / 100.0 + jnp.sum(shifted**2 - multipliers**2) / (2 * penalty)

    return path, outputs, lagrangian


def _time_compiled(functions: dict, argument, repeats: int, block: int = 10):
    """Compile each function once, then time them interleaved (so that load on a
    shared machine hits all alike): each measurement is the mean of ``block``
    consecutive calls."""
    import jax

    compile_s, times = {}, {name: [] for name in functions}
    for name, fn in functions.items():
        start = time.perf_counter()
        jax.block_until_ready(fn(argument))
        compile_s[name] = time.perf_counter() - start
    for i in range(repeats):
        for name, fn in functions.items():
            start = time.perf_counter()
            for j in range(block):
                jax.block_until_ready(fn(argument + 1e-6 * (i * block + j)))
            times[name].append((time.perf_counter() - start) / block)
    return compile_s, times


def section_gradient(ctx) -> dict:
    """Value-and-gradient of the optimizer's objective over the value alone."""
    import jax
    import jax.numpy as jnp

    import deployjax as dj
    from deployjax import canonical_case

    case = canonical_case(dj.default_case().without_study_settings())
    path, outputs, lagrangian = _gradient_problem(
        case, dj.REVERSE_MODE, dj.FORWARD_MODE
    )
    v = jnp.asarray(float(dj.get_parameter(case, path)))
    one = jnp.ones_like(v)
    functions = {
        "value": jax.jit(lambda v: lagrangian(v)),
        "reverse_value_and_grad": jax.jit(jax.value_and_grad(lambda v: lagrangian(v))),
        "forward_jvp": jax.jit(
            lambda v: jax.jvp(lambda u: lagrangian(u, dj.FORWARD_MODE), (v,), (one,))
        ),
        "optimizer_jacfwd_outputs": jax.jit(
            lambda v: jax.jacfwd(lambda u: outputs(u, dj.FORWARD_MODE))(v)
        ),
    }
    repeats = 8 if ctx.quick else 30
    compile_s, times = _time_compiled(functions, v, repeats)
    value, gradient = functions["reverse_value_and_grad"](v)
    _, tangent = functions["forward_jvp"](v)
    h = 1e-4 * float(v)
    fd = (float(functions["value"](v + h)) - float(functions["value"](v - h))) / (2 * h)
    base = times["value"]
    return {
        "function": "augmented Lagrangian of the optimizer's objective and four "
        "margins (unit multipliers and penalty, all terms active)",
        "variable": path,
        "at": float(v),
        "value": float(value),
        "gradient_reverse": float(gradient),
        "gradient_forward": float(tangent),
        "gradient_central_difference": fd,
        "compile_s": compile_s,
        "time_s": {name: spread(t) for name, t in times.items()},
        "ratio_reverse": ratio_spread(times["reverse_value_and_grad"], base),
        "ratio_forward": ratio_spread(times["forward_jvp"], base),
        "ratio_optimizer_jacfwd": ratio_spread(times["optimizer_jacfwd_outputs"], base),
    }


def section_end_to_end(ctx) -> dict:
    """Wall time of ``deployjax optimize`` per system and ``deployjax trade``, each
    from a fresh process with an empty compilation cache."""
    command = deployjax_command()
    repeats = 1 if ctx.quick else 2
    out = {"optimize": {}, "trade": {}}
    runs = [
        (f"optimize --system {s}", ["optimize", "--system", s, "--json"])
        for s in ("mortar", "drogue", "rocket")
    ]
    runs.append(("trade", ["trade", "--json"]))
    for label, args in runs:
        walls, rcs, summary = [], [], None
        for rep in range(repeats):
            with tempfile.TemporaryDirectory() as directory:
                done = run_process(
                    [*command, *args],
                    {"DEPLOYJAX_CACHE_DIR": directory, "DEPLOYJAX_NO_CACHE": None},
                )
                walls.append(done["wall_s"])
                rcs.append(done["returncode"])
                parsed = parse_json(done["stdout"])
                if parsed is None:
                    summary = {"error": done["stderr_tail"]}
                elif label == "trade":
                    summary = {"recommended": parsed.get("recommended")}
                    if not ctx.quick and rep == repeats - 1:
                        again = run_process(
                            [*command, *args],
                            {
                                "DEPLOYJAX_CACHE_DIR": directory,
                                "DEPLOYJAX_NO_CACHE": None,
                            },
                        )
                        out["trade"]["warm_cache_s"] = again["wall_s"]
                else:
                    summary = {
                        "feasible": parsed.get("feasible"),
                        "objective": parsed.get("objective"),
                        "iterations": parsed.get("iterations"),
                    }
        entry = {"cold_s": spread(walls), "returncodes": rcs, "result": summary}
        if label == "trade":
            out["trade"].update(entry)
        else:
            out["optimize"][label.split()[-1]] = entry
        log(f"  {label}: {np.median(walls):.1f} s")
    return out


def section_memory(ctx) -> dict:
    """Peak resident memory of ``deployjax montecarlo -n N --json`` (the process's
    own maximum RSS, from ``os.wait4``), for N = 10^6 and for one chunk."""
    command = deployjax_command()
    n = 20000 if ctx.quick else 1_000_000
    out = {"note": "quick run: n is smaller than 10^6" if ctx.quick else ""}
    for label, samples in (("one_chunk", 1024), ("large", n)):
        # An empty cache each: both runs compile (compilation is part of the peak).
        with tempfile.TemporaryDirectory() as directory:
            env = {"DEPLOYJAX_CACHE_DIR": directory, "DEPLOYJAX_NO_CACHE": None}
            done = run_process(
                [*command, "montecarlo", "-n", str(samples), "--json"],
                env,
                timeout=3600,
            )
            parsed = parse_json(done["stdout"]) or {}
            out[label] = {
                "samples": samples,
                "peak_rss_gib": done["max_rss_bytes"] / 2**30,
                "wall_s": done["wall_s"],
                "returncode": done["returncode"],
                "simulation_rate_per_s": parsed.get("simulation_rate"),
                "compile_time_s": parsed.get("compile_time"),
                "wall_time_s": parsed.get("wall_time"),
                "error": None if parsed else done["stderr_tail"],
            }
            log(f"  montecarlo -n {samples}: {out[label]['peak_rss_gib']:.2f} GiB")
    out["per_sample_host_bytes"] = (
        (out["large"]["peak_rss_gib"] - out["one_chunk"]["peak_rss_gib"])
        * 2**30
        / max(n - 1024, 1)
    )
    return out


def _cost(compiled) -> dict:
    analysis = compiled.cost_analysis()
    if isinstance(analysis, list | tuple):
        analysis = analysis[0] if analysis else {}
    analysis = analysis or {}
    return {
        "flops": float(analysis.get("flops", float("nan"))),
        "transcendentals": float(analysis.get("transcendentals", 0.0)),
        "bytes_accessed": float(analysis.get("bytes accessed", float("nan"))),
    }


class _CountingDiffrax:
    """``diffrax`` with ``diffeqsolve`` reporting each solve's accepted and rejected
    steps through ``jax.debug.callback`` (patched into deployjax._simulate while
    one function is traced; the library itself only sums the accepted steps)."""

    def __init__(self, real, records):
        self._real, self._records = real, records

    def __getattr__(self, name):
        return getattr(self._real, name)

    def diffeqsolve(self, *args, **kwargs):
        import jax

        solution = self._real.diffeqsolve(*args, **kwargs)
        jax.debug.callback(
            lambda a, r: self._records.append((int(a), int(r))),
            solution.stats["num_accepted_steps"],
            solution.stats["num_rejected_steps"],
        )
        return solution


def _step_counts(case, count: int, chunk: int) -> dict:
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    import deployjax as dj
    import deployjax._simulate as sim

    records: list[tuple[int, int]] = []
    real = sim.diffrax
    sim.diffrax = _CountingDiffrax(real, records)
    try:
        fn = eqx.filter_jit(lambda c: sim.simulate_case(c, save_series=False))
        base = sim.canonical_case(case.without_study_settings())
        values = dj.draw_samples(case, np.arange(count), seed=0)
        per_sample = []
        for i in range(count):
            records.clear()
            sample = dj.set_parameters(
                base, {p: jnp.asarray(v[i]) for p, v in values.items()}
            )
            jax.block_until_ready(fn(sample))
            jax.effects_barrier()
            per_sample.append(list(records))
    finally:
        sim.diffrax = real
    accepted = np.array([[a for a, _ in s] for s in per_sample])  # sample x segment
    rejected = np.array([[r for _, r in s] for s in per_sample])
    total = accepted + rejected
    chunks = [total[i : i + chunk] for i in range(0, count, chunk)]
    lockstep = float(np.mean([c.max(axis=0).sum() for c in chunks]))
    return {
        "samples": count,
        "accepted_per_deployment": spread(accepted.sum(axis=1)),
        "rejected_per_deployment": spread(rejected.sum(axis=1)),
        "accepted_per_segment_mean": accepted.mean(axis=0).tolist(),
        "rejected_per_segment_mean": rejected.mean(axis=0).tolist(),
        "steps_per_segment_mean": total.mean(axis=0).tolist(),
        "steps_per_segment_max": total.max(axis=0).tolist(),
        "mean_steps_per_deployment": float(total.sum(axis=1).mean()),
        "mean_accepted_per_deployment": float(accepted.sum(axis=1).mean()),
        "lockstep_steps_per_chunk_of": chunk,
        "lockstep_steps_per_deployment": lockstep,
        "vmap_step_efficiency": float(total.sum(axis=1).mean()) / lockstep,
    }


def section_flops(ctx) -> dict:
    """Floating-point operations per deployment and the compute-bound floor."""
    import diffrax
    import jax
    import jax.numpy as jnp

    import deployjax as dj
    from deployjax import canonical_case, segment_at
    from deployjax.internal import tension_and_rate, vector_field

    case = dispersed_case()
    counts = _step_counts(case, 256 if ctx.quick else 1024, 1024)

    plain = canonical_case(dj.default_case())
    segment = segment_at(plain, 0, False)
    dynamics = dj.FlightDynamics()
    y0 = jnp.array([0.0, 38.0, 450.0, 40000.0])
    t0, t1 = jnp.asarray(0.0), jnp.asarray(1e-3)

    def rhs(t, y, case, segment):
        return vector_field(t, y, (case, segment, dynamics))

    solver = diffrax.Tsit5()
    term = diffrax.ODETerm(vector_field)
    state = solver.init(term, t0, t1, y0, (plain, segment, dynamics))

    def step(t0, t1, y, case, segment, state):
        y1, error, dense, _, _ = solver.step(
            term, t0, t1, y, (case, segment, dynamics), state, made_jump=False
        )
        return y1, error, dense

    def save(t, y, case, segment):
        args = (case, segment, dynamics)
        return tension_and_rate(t, y, *args), vector_field(t, y, args)

    cost_rhs = _cost(jax.jit(rhs).lower(t0, y0, plain, segment).compile())
    cost_step = _cost(jax.jit(step).lower(t0, t1, y0, plain, segment, state).compile())
    cost_save = _cost(jax.jit(save).lower(t0, y0, plain, segment).compile())
    stages = 6  # Tsit5: 7 stages, first same as last: 6 new evaluations per step
    per_step = cost_step["flops"] + cost_save["flops"]
    per_deployment = (
        counts["mean_steps_per_deployment"] * cost_step["flops"]
        + counts["mean_accepted_per_deployment"] * cost_save["flops"]
    )
    per_deployment_lockstep = counts["lockstep_steps_per_deployment"] * per_step

    # Machine peak: a large float64 matrix product.
    size = 2048 if jax.devices()[0].platform == "cpu" else 8192
    key = jax.random.key(0)
    a = jax.random.normal(key, (size, size), dtype=jnp.float64)
    matmul = jax.jit(lambda a, b: a @ b)
    jax.block_until_ready(matmul(a, a))
    times = timed(lambda: matmul(a, a), 3 if ctx.quick else 7)
    peak = 2.0 * size**3 / min(times)
    return {
        "steps": counts,
        "rhs_cost": cost_rhs,
        "tsit5_step_cost": cost_step,
        "save_fn_cost": cost_save,
        "stages_per_step": stages,
        "flops_rhs_x_stages": cost_rhs["flops"] * stages,
        "flops_per_step": per_step,
        "flops_per_deployment": per_deployment,
        "flops_per_deployment_lockstep": per_deployment_lockstep,
        "excluded": "step-size control, event checks and root finding, the minimum "
        "of T_V, buffer writes and loop bookkeeping",
        "peak_flops_matmul_f64": peak,
        "matmul_size": size,
        "matmul_s": spread(times),
        "floor_throughput_per_s": peak / per_deployment,
        "floor_throughput_lockstep_per_s": peak / per_deployment_lockstep,
    }


def _worker_throughput(max_steps_list, chunk: int, samples: int, repeats: int):
    """(subprocess) monte_carlo throughput for each max_steps, in this process's
    JAX configuration (XLA_FLAGS set by the parent)."""
    import jax

    import deployjax as dj

    case = dispersed_case()
    out = {
        "devices": len(jax.local_devices()),
        "xla_flags": os.environ.get("XLA_FLAGS"),
    }
    for max_steps in max_steps_list:
        c = with_max_steps(case, max_steps)
        start = time.perf_counter()
        dj.monte_carlo(c, chunk, seed=99, chunk_size=chunk)
        first = time.perf_counter() - start
        rates = []
        for rep in range(repeats):
            start = time.perf_counter()
            result = dj.monte_carlo(c, samples, seed=rep + 1, chunk_size=chunk)
            rates.append(samples / (time.perf_counter() - start))
        out[str(max_steps)] = {
            "throughput_per_s": spread(rates),
            "first_chunk_call_s": first,
            "outcomes": result.outcomes(),
        }
    return out


def _run_worker(flags: str, max_steps_list, chunk, samples, repeats) -> dict:
    argv = [sys.executable, str(Path(__file__).resolve()), "--worker", "throughput"]
    argv += ["--worker-max-steps", *map(str, max_steps_list)]
    argv += ["--worker-chunk", str(chunk), "--worker-samples", str(samples)]
    argv += ["--worker-repeats", str(repeats)]
    done = run_process(argv, {"XLA_FLAGS": flags or None}, timeout=1800)
    parsed = (
        parse_json(done["stdout"].strip().splitlines()[-1]) if done["stdout"] else None
    )
    return parsed or {"error": done["stderr_tail"]}


def _worker_processes(samples: int, repeats: int) -> dict:
    """(one of P subprocesses, a jax.distributed job set up by the parent)
    monte_carlo throughput after a warm-up run; process 0 reports."""
    import jax

    import deployjax as dj

    case = dispersed_case()
    processes = jax.process_count()
    start = time.perf_counter()
    dj.monte_carlo(case, 1024 * processes, seed=99)
    first = time.perf_counter() - start
    rates = []
    for rep in range(repeats):
        start = time.perf_counter()
        result = dj.monte_carlo(case, samples, seed=rep + 1)
        rates.append(samples / (time.perf_counter() - start))
    return {
        "processes": processes,
        "cpus_of_process_0": sorted(os.sched_getaffinity(0)),
        "throughput_per_s": spread(rates),
        "warm_up_call_s": first,
        "outcomes": result.outcomes(),
    }


def run_local_processes(processes: int, samples: int, repeats: int) -> dict:
    """Throughput of ``processes`` pinned processes on this machine, as
    ``deployjax montecarlo --processes`` runs them (deployjax._distributed); a
    single process is pinned to one core."""
    from deployjax.internal import local_environments

    argv = [sys.executable, str(Path(__file__).resolve()), "--worker", "processes"]
    argv += ["--worker-samples", str(samples), "--worker-repeats", str(repeats)]
    runs = []
    for env in local_environments(processes):
        if processes == 1:  # one process pinned to one core
            env["DEPLOYJAX_CPUS"] = env["DEPLOYJAX_CPUS"].split(",")[0]
        runs.append(
            subprocess.Popen(
                argv,
                env=env,
                cwd=ROOT,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
        )
    outputs = [run.communicate(timeout=1800) for run in runs]
    if any(run.returncode for run in runs):
        return {"error": " | ".join(err[-500:] for _, err in outputs)}
    return parse_json(outputs[0][0].strip().splitlines()[-1]) or {"error": "no JSON"}


def section_levers(ctx) -> dict:
    """Levers from the issue, measured with the library's public settings (no
    library change): max_steps, chunk size, host devices, XLA CPU flags, the
    reverse-mode checkpoints, float32, and the compile time of max_steps."""
    import diffrax
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    import deployjax as dj
    from deployjax import canonical_case

    case = dispersed_case()
    n = 2048 if ctx.quick else 8192
    repeats = 1 if ctx.quick else 2
    out = {"samples": n}

    # max_steps: a batch saves no step (the minimum of T_V is tracked in the solver
    # state, deployjax/_tracking.py), so the cost per step should not depend on
    # max_steps any more; before, every while iteration under vmap selected the
    # max_steps-long saved-step buffers of every lane.
    dj.monte_carlo(case, 1024, seed=99)
    default = dj.monte_carlo(case, n, seed=1)
    sweep = {}
    for max_steps in (32, 64, 128, 256):
        c = with_max_steps(case, max_steps)
        start = time.perf_counter()
        dj.monte_carlo(c, 1024, seed=99)
        first = time.perf_counter() - start
        rates = []
        for _ in range(repeats):
            start = time.perf_counter()
            result = dj.monte_carlo(c, n, seed=1)
            rates.append(n / (time.perf_counter() - start))
        ok = result.status == default.status
        sweep[str(max_steps)] = {
            "throughput_per_s": spread(rates),
            "first_chunk_call_s": first,
            "outcomes": result.outcomes(),
            "max_abs_diff_deployment_time_s": float(
                np.max(np.abs(result.deployment_time - default.deployment_time)[ok])
            ),
            "max_abs_diff_min_tension_N": float(
                np.max(np.abs(result.min_tension - default.min_tension)[ok])
            ),
        }
        log(f"  max_steps {max_steps}: {np.median(rates):.0f}/s")
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        dj.monte_carlo(case, n, seed=1)
        rates.append(n / (time.perf_counter() - start))
    sweep[str(int(case.simulation.max_steps))] = {"throughput_per_s": spread(rates)}
    out["max_steps"] = sweep

    # Chunk size (at max_steps 64, as before the tracker, for comparison).
    c64 = with_max_steps(case, 64)
    chunks = {}
    for chunk in (256, 4096):
        dj.monte_carlo(c64, chunk, seed=99, chunk_size=chunk)
        rates = []
        for _ in range(repeats):
            start = time.perf_counter()
            dj.monte_carlo(c64, max(n, chunk), seed=1, chunk_size=chunk)
            rates.append(max(n, chunk) / (time.perf_counter() - start))
        chunks[str(chunk)] = {"throughput_per_s": spread(rates)}
    out["chunk_size_at_max_steps_64"] = chunks

    # Separate processes: host devices and XLA CPU flags (set before JAX starts).
    if jax.devices()[0].platform == "cpu":
        cores = os.cpu_count() or 1
        out["subprocess_baseline"] = _run_worker("", [64], 1024, n, repeats)
        out["host_devices"] = {
            "devices": cores,
            "flags": f"--xla_force_host_platform_device_count={cores}",
            "result": _run_worker(
                f"--xla_force_host_platform_device_count={cores}",
                [64, 1024],
                1024 * cores,
                n * cores,
                repeats,
            ),
        }
        out["xla_cpu_use_thunk_runtime_false"] = _run_worker(
            "--xla_cpu_use_thunk_runtime=false", [64], 1024, n, repeats
        )
        out["xla_cpu_enable_fast_math"] = _run_worker(
            "--xla_cpu_enable_fast_math=true", [64], 1024, n, repeats
        )

    # Compile time of simulate against max_steps (the CLI's function, fresh jit).
    compile_times = {}
    for max_steps in (64, 1024):
        c = canonical_case(with_max_steps(dj.default_case(), max_steps))
        fn = eqx.filter_jit(dj.simulate_case)
        start = time.perf_counter()
        lowered = fn.lower(c)
        middle = time.perf_counter()
        lowered.compile()
        compile_times[str(max_steps)] = {
            "trace_and_lower_s": middle - start,
            "compile_s": time.perf_counter() - middle,
        }
    out["simulate_compile_vs_max_steps"] = compile_times

    # Reverse mode with as many checkpoints as steps, at max_steps 64.
    small = canonical_case(
        with_max_steps(dj.default_case(), 64).without_study_settings()
    )
    adjoint = diffrax.RecursiveCheckpointAdjoint(checkpoints=64)
    _, _, lagrangian = _gradient_problem(small, adjoint, dj.FORWARD_MODE)
    v = jnp.asarray(float(dj.get_parameter(small, "mortar.ejection_velocity")))
    compile_s, times = _time_compiled(
        {
            "value": jax.jit(lambda v: lagrangian(v)),
            "reverse_value_and_grad": jax.jit(
                jax.value_and_grad(lambda v: lagrangian(v))
            ),
        },
        v,
        5 if ctx.quick else 20,
    )
    out["reverse_mode_max_steps_64_checkpoints_64"] = {
        "compile_s": compile_s,
        "time_s": {k: spread(t) for k, t in times.items()},
        "ratio": ratio_spread(times["reverse_value_and_grad"], times["value"]),
    }

    # float32: the case's leaves cast to float32, solved at rtol = atol = 1e-5.
    try:
        data = dj.case_to_dict(dj.default_case())
        data["simulation"].update(rtol=1e-5, atol=1e-5, max_steps=64)
        c32 = jax.tree.map(
            lambda leaf: jnp.asarray(leaf, jnp.float32),
            canonical_case(dj.case_from_dict(data)),
        )
        r = eqx.filter_jit(lambda c: dj.simulate_case(c, save_series=False))(c32)
        out["float32"] = {"deployment_time": float(r.deployment_time)}
    except Exception as error:  # noqa: BLE001 - recorded, not raised
        out["float32"] = {"error": f"{type(error).__name__}: {str(error)[:300]}"}

    # The optimizer's forward-mode Jacobian and the persistent cache.
    if not ctx.quick:
        command = [*deployjax_command(), "optimize", "--system", "drogue", "--json"]
        cache = {}
        for label, extra in (("default", None), ("EQX_ON_ERROR=nan", "nan")):
            with tempfile.TemporaryDirectory() as directory:
                env = {"DEPLOYJAX_CACHE_DIR": directory, "DEPLOYJAX_NO_CACHE": None}
                env["EQX_ON_ERROR"] = extra
                cold = run_process(command, env)["wall_s"]
                warm = run_process(command, env)["wall_s"]
            cache[label] = {"cold_s": cold, "warm_cache_s": warm}
        out["optimize_drogue_persistent_cache"] = cache
    return out


# ----------------------------------------------------------------- summary, main


def _fmt(
    s: dict | None, scale: float = 1.0, unit: str = "", digits: int = 3, iqr=False
) -> str:
    """``median [min-max] xN`` (``[q1-q3 IQR]`` with ``iqr``)."""
    if not s or s.get("median") is None:
        return "n/a"
    low, high = ("q1", "q3") if iqr else ("min", "max")
    m, lo, hi = (s[k] * scale for k in ("median", low, high))
    text = f"{m:.{digits}g}{unit}"
    if s.get("repeats", 1) > 1:
        text += f" [{lo:.{digits}g}-{hi:.{digits}g}{' IQR' if iqr else ''}]"
        text += f" x{s['repeats']}"
    return text


def _get(d, *keys):
    for key in keys:
        if not isinstance(d, dict) or key not in d:
            return None
        d = d[key]
    return d


def summary_rows(sections: dict) -> list[dict]:
    rows = []

    def add(figure, measured, target="", value=None, goal=None, larger=True):
        met = ""
        if value is not None and goal is not None:
            met = "yes" if (value >= goal if larger else value <= goal) else "NO"
        rows.append(
            {"figure": figure, "measured": measured, "target": target, "met": met}
        )

    lat = sections.get("latency", {})
    if lat.get("simulate_s"):
        add(
            "simulate latency, compiled (default case)",
            _fmt(lat.get("simulate_s"), 1e3, " ms"),
        )
        add("  same, save_series=False", _fmt(lat["simulate_no_series_s"], 1e3, " ms"))
    cold = sections.get("cold_start", {})
    cold_rows = (
        ("cold `deployjax simulate --json` (empty cache)", "cold_s"),
        ("  with a warm compilation cache", "warm_cache_s"),
        ("  with the cache off", "no_cache_s"),
    )
    goals = {
        "cold_s": TARGETS["cold_simulate_s"],
        "warm_cache_s": TARGETS["warm_simulate_s"],
    }
    for label, key in cold_rows if "cold_s" in cold else ():
        s, goal = cold[key], goals.get(key)
        target = f"<= {goal} s" if goal else ""
        add(label, _fmt(s, unit=" s"), target, s["median"], goal, larger=False)
    stages = cold.get("breakdown_no_cache_s") or {}
    for stage, value in stages.items():
        add(f"  stage (in process, no cache): {stage}", _fmt(value, unit=" s"))
    tp = sections.get("throughput", {})
    largest = None
    for n, entry in (tp.get("sizes") or {}).items():
        s = entry["throughput_per_s"]
        goal = TARGETS["throughput_1e5_per_s"] if n == "100000" else None
        add(
            f"batch throughput, {int(n):,} samples",
            _fmt(s, unit="/s"),
            f">= {goal:,.0f}/s" if goal else "",
            _get(s, "median"),
            goal,
        )
        largest = (f"{int(n):,} samples", s["median"])
    for count, entry in (tp.get("local_processes") or {}).items():
        if "throughput_per_s" not in entry:
            continue
        s, goal = entry["throughput_per_s"], TARGETS["throughput_1e5_per_s"]
        label = (
            "  1 process pinned to one core"
            if count == "1"
            else f"  {count} pinned processes (montecarlo --processes {count})"
        )
        add(
            f"{label}, {tp['local_processes_samples']:,} samples",
            _fmt(s, unit="/s"),
            f">= {goal:,.0f}/s",
            s["median"],
            goal,
        )
        if count != "1" and s["median"] > (largest[1] if largest else 0):
            largest = (f"{count} processes", s["median"])
    sp = sections.get("scipy", {})
    if sp.get("timing"):
        best = sp["best_method"]
        timing = sp["timing"][best]
        add(
            f"scipy loop ({best}, rtol {timing['rtol']:g}), per sample in Python",
            _fmt(timing["throughput_per_s"], unit="/s"),
        )
        for method, t in sp["timing"].items():
            if method != best:
                add(
                    f"  {method} at rtol {t['rtol']:g}",
                    _fmt(t["throughput_per_s"], unit="/s"),
                )
        dj_err = sp["deployjax_default_errors"]
        sc_err = sp["matched_errors"][best]
        add(
            "  accuracy p95 vs DOP853 1e-12: deployjax | scipy",
            f"t {dj_err['deployment_time_rel']['p95']:.1e} | {sc_err['deployment_time_rel']['p95']:.1e} rel; "
            f"T_min {dj_err['min_tension_abs_N']['p95']:.1e} | {sc_err['min_tension_abs_N']['p95']:.1e} N",
        )
        if largest:
            ratio = largest[1] / timing["throughput_per_s"]["median"]
            add(
                f"throughput ratio deployjax ({largest[0]}) / scipy",
                f"{ratio:.3g}x",
                f">= {TARGETS['scipy_ratio']:.0f}x",
                ratio,
                TARGETS["scipy_ratio"],
            )
    gr = sections.get("gradient", {})
    if gr.get("time_s"):
        add(
            "value of the optimizer's objective (compiled)",
            _fmt(gr["time_s"]["value"], 1e3, " ms"),
        )
        for label, key in (
            ("value-and-gradient / value, reverse mode", "ratio_reverse"),
            ("value-and-gradient / value, forward mode (1 variable)", "ratio_forward"),
        ):
            s = gr[key]
            add(
                label,
                _fmt(s, unit="x", iqr=True),
                f"<= {TARGETS['gradient_ratio']:.0f}x",
                s["median"],
                TARGETS["gradient_ratio"],
                larger=False,
            )
        add(
            "  optimizer's jacfwd of objective + 4 margins / value",
            _fmt(gr["ratio_optimizer_jacfwd"], unit="x", iqr=True),
        )
        add(
            "  compile: value | reverse | forward (s)",
            " | ".join(
                f"{gr['compile_s'][k]:.1f}"
                for k in ("value", "reverse_value_and_grad", "forward_jvp")
            ),
        )
    e2e = sections.get("end_to_end", {})
    for system, entry in (e2e.get("optimize") or {}).items():
        add(
            f"`deployjax optimize --system {system}`, cold",
            _fmt(entry["cold_s"], unit=" s"),
        )
    if _get(e2e, "trade", "cold_s"):
        s = e2e["trade"]["cold_s"]
        add(
            "`deployjax trade`, cold",
            _fmt(s, unit=" s"),
            f"<= {TARGETS['trade_cold_s']:.0f} s",
            s["median"],
            TARGETS["trade_cold_s"],
            larger=False,
        )
        if "warm_cache_s" in e2e["trade"]:
            add(
                "  same, second run (warm cache)",
                f"{e2e['trade']['warm_cache_s']:.3g} s",
            )
    mem = sections.get("memory", {})
    if _get(mem, "large", "peak_rss_gib") is not None:
        large = mem["large"]
        goal = TARGETS["memory_1e6_gib"]
        add(
            f"peak RSS, `deployjax montecarlo -n {large['samples']:,}`",
            f"{large['peak_rss_gib']:.2f} GiB ({large['throughput_per_s'] or 0:.0f}/s, {large['wall_s']:.0f} s)",
            f"<= {goal} GiB" + (" (at 10^6)" if large["samples"] != 1_000_000 else ""),
            large["peak_rss_gib"] if large["samples"] == 1_000_000 else None,
            goal,
            larger=False,
        )
        add(
            "  one chunk (1,024 samples)", f"{mem['one_chunk']['peak_rss_gib']:.2f} GiB"
        )
    fl = sections.get("flops", {})
    if fl.get("flops_per_deployment"):
        steps = fl["steps"]
        add(
            "steps per deployment: accepted + rejected | lockstep (vmap)",
            f"{steps['mean_accepted_per_deployment']:.1f} + "
            f"{steps['mean_steps_per_deployment'] - steps['mean_accepted_per_deployment']:.1f}"
            f" | {steps['lockstep_steps_per_deployment']:.1f} (per segment: "
            + ", ".join(
                f"{a:.1f}+{r:.1f}"
                for a, r in zip(
                    steps["accepted_per_segment_mean"],
                    steps["rejected_per_segment_mean"],
                    strict=True,
                )
            )
            + ")",
        )
        add(
            "FLOPs: per RHS | per step | per deployment",
            f"{fl['rhs_cost']['flops']:.0f} | {fl['flops_per_step']:.0f} | {fl['flops_per_deployment']:.3g}",
        )
        add(
            "machine peak (f64 matmul)",
            f"{fl['peak_flops_matmul_f64'] / 1e9:.1f} GFLOP/s",
        )
        add("compute-bound floor", f"{fl['floor_throughput_per_s']:.3g}/s")
        if largest:
            add("measured / floor", f"{largest[1] / fl['floor_throughput_per_s']:.2e}")
    lv = sections.get("levers", {})
    for max_steps, entry in (lv.get("max_steps") or {}).items():
        add(
            f"lever: max_steps {max_steps}, chunk 1024",
            _fmt(entry["throughput_per_s"], unit="/s"),
        )
    hd = _get(lv, "host_devices", "result")
    if isinstance(hd, dict):
        for key in ("64", "1024"):
            if key in hd:
                add(
                    f"lever: {hd['devices']} host devices, max_steps {key}",
                    _fmt(hd[key]["throughput_per_s"], unit="/s"),
                )
    for key, label in (
        ("subprocess_baseline", "lever: subprocess baseline, max_steps 64"),
        (
            "xla_cpu_use_thunk_runtime_false",
            "lever: --xla_cpu_use_thunk_runtime=false, max_steps 64",
        ),
        (
            "xla_cpu_enable_fast_math",
            "lever: --xla_cpu_enable_fast_math=true, max_steps 64",
        ),
    ):
        if _get(lv, key, "64"):
            add(label, _fmt(lv[key]["64"]["throughput_per_s"], unit="/s"))
    for label, entry in (lv.get("optimize_drogue_persistent_cache") or {}).items():
        add(
            f"lever: `optimize --system drogue` {label}: cold | second run",
            f"{entry['cold_s']:.3g} s | {entry['warm_cache_s']:.3g} s",
        )
    rm = lv.get("reverse_mode_max_steps_64_checkpoints_64")
    if rm:
        add(
            "lever: reverse mode, max_steps 64, 64 checkpoints",
            _fmt(rm["ratio"], unit="x", iqr=True),
        )
    return rows


def print_table(info: dict, rows: list[dict], quick: bool) -> None:
    print()
    print(
        f"deployjax benchmarks{' (--quick)' if quick else ''}: {info['cpu_model']}, "
        f"{info['cores']} cores, {info['memory_gib']} GiB; JAX {info['jax']} on "
        f"{info['platform']} ({info['device_kind']}); load at start "
        f"{', '.join(f'{x:.2f}' for x in info['load_average_at_start'])}"
    )
    widths = [
        max(
            len(r[k])
            for r in rows
            + [dict(figure="figure", measured="measured", target="target", met="met?")]
        )
        for k in ("figure", "measured", "target", "met")
    ]
    header = ("figure", "measured (median [min-max] x repeats)", "target", "met?")
    widths = [max(w, len(h)) for w, h in zip(widths, header, strict=True)]
    line = "  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))
    print(line)
    print("-" * len(line))
    for r in rows:
        cells = (r["figure"], r["measured"], r["target"], r["met"])
        print("  ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)))


def _previous_entry(path: Path, key: str) -> dict:
    try:
        return json.loads(path.read_text())["devices"][key]
    except (OSError, ValueError, KeyError, TypeError):
        return {}


def write_results(path: Path, key: str, entry: dict) -> None:
    data = {}
    if path.exists():
        try:
            data = json.loads(path.read_text())
        except ValueError:
            data = {}
    if not isinstance(data.get("devices"), dict):
        data = {"devices": {}}
    data["about"] = (
        "deployjax benchmarks (benchmarks/run.py): one entry per device; each figure "
        "a median with min, max, quartiles and repeats"
    )
    data["devices"][key] = entry
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1, allow_nan=True) + "\n")


class _Context:
    def __init__(self, quick: bool):
        self.quick = quick


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, few repeats")
    parser.add_argument(
        "--skip",
        action="append",
        default=[],
        help=f"skip a section: {', '.join(SECTIONS)}",
    )
    parser.add_argument("--output", default=str(HERE / "results.json"))
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument(
        "--worker-max-steps", type=int, nargs="+", help=argparse.SUPPRESS
    )
    parser.add_argument("--worker-chunk", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--worker-samples", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--worker-repeats", type=int, default=2, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    sys.path.insert(0, str(HERE))

    import deployjax  # noqa: F401  (float64 on)

    if args.worker == "processes":
        print(json.dumps(_worker_processes(args.worker_samples, args.worker_repeats)))
        return 0
    if args.worker == "throughput":
        print(
            json.dumps(
                _worker_throughput(
                    args.worker_max_steps,
                    args.worker_chunk,
                    args.worker_samples,
                    args.worker_repeats,
                )
            )
        )
        return 0
    skip = {
        name.strip() for item in args.skip for name in item.split(",") if name.strip()
    }
    unknown = skip - set(SECTIONS)
    if unknown:
        parser.error(
            f"--skip: unknown sections {sorted(unknown)}; choose from {', '.join(SECTIONS)}"
        )
    ctx = _Context(args.quick)
    info = machine_info()
    log(f"machine: {device_key(info)}, {info['cores']} cores; quick={args.quick}")
    started = time.perf_counter()
    sections = {}
    for name in SECTIONS:
        if name in skip:
            continue
        log(f"{name} ...")
        start = time.perf_counter()
        try:
            sections[name] = globals()[f"section_{name}"](ctx)
        except Exception as error:  # noqa: BLE001 - one section's failure is reported
            sections[name] = {
                "error": f"{type(error).__name__}: {error}",
                "traceback": traceback.format_exc()[-3000:],
            }
            log(f"{name} failed: {type(error).__name__}: {error}")
        sections[name]["section_wall_s"] = time.perf_counter() - start
        log(f"{name} done in {sections[name]['section_wall_s']:.0f} s")
    key = device_key(info) + (" [quick]" if args.quick else "")
    # Skipped sections keep their figures from this device's previous entry.
    previous = _previous_entry(Path(args.output), key)
    for name in sorted(skip):
        if name in previous.get("sections", {}):
            sections[name] = {
                **previous["sections"][name],
                "carried_over_from": previous.get("date"),
            }
    sections = {name: sections[name] for name in SECTIONS if name in sections}
    rows = summary_rows(sections)
    print_table(info, rows, args.quick)
    entry = {
        "machine": info,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "command": "python benchmarks/run.py "
        + " ".join(argv if argv is not None else sys.argv[1:]),
        "quick": args.quick,
        "skipped": sorted(skip),
        "wall_s": time.perf_counter() - started,
        "peak_rss_gib_harness": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        / 2**20,
        "targets": TARGETS,
        "summary": rows,
        "sections": sections,
    }
    write_results(Path(args.output), key, entry)
    log(f"wrote {args.output} (entry {key!r})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
