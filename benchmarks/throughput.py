"""Section ``throughput``: deployments per second of ``monte_carlo`` in this
process, and (on a CPU) of pinned local processes as ``deployjax montecarlo
--processes`` runs them (``run.py --worker processes``: :func:`worker_processes`).

:func:`largest_throughput` is the figure that the scipy and flops rows compare with.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
from _common import ROOT, RUNNER, TARGETS, dispersed_case, log, parse_json, spread
from summary import Rows, fmt, get


def measure(ctx) -> dict:
    """Deployments per second of ``monte_carlo`` (vmapped chunks of 1024, default
    tolerance) on the dispersed default case, after compilation (a quick run: one
    chunk, and only the largest count of pinned processes)."""
    import jax

    import deployjax as dj

    case = dispersed_case()
    sizes = (1000,) if ctx.quick else (1000, 10000, 100000)
    repeats = 1 if ctx.quick else 3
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
        n = 2048 if ctx.quick else 100000
        out["local_processes_samples"] = n
        out["local_processes"] = {}
        counts = sorted({1, len(os.sched_getaffinity(0))})
        for count in counts[-1:] if ctx.quick else counts:
            entry = run_local_processes(count, n, repeats)
            out["local_processes"][str(count)] = entry
            if ctx.quick and "error" in entry:
                raise RuntimeError(f"{count} pinned processes: {entry['error']}")
            rate = get(entry, "throughput_per_s", "median")
            log(f"  {count} pinned process(es), n={n}: {rate or 0:.0f}/s")
    return out


def worker_processes(samples: int, repeats: int) -> dict:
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

    argv = [sys.executable, str(RUNNER), "--worker", "processes"]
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


def rows(sections: dict) -> list[dict]:
    """The summary table's rows of the throughput section."""
    out = Rows()
    add = out.add
    tp = sections.get("throughput", {})
    for n, entry in (tp.get("sizes") or {}).items():
        s = entry["throughput_per_s"]
        goal = TARGETS["throughput_1e5_per_s"] if n == "100000" else None
        add(
            f"batch throughput, {int(n):,} samples",
            fmt(s, unit="/s"),
            f">= {goal:,.0f}/s" if goal else "",
            get(s, "median"),
            goal,
        )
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
            fmt(s, unit="/s"),
            f">= {goal:,.0f}/s",
            s["median"],
            goal,
        )
    return out


def largest_throughput(sections: dict) -> tuple[str, float] | None:
    """deployjax's best measured throughput, ``(label, per second)``: that of the
    largest batch, or of several pinned processes where they did better; None
    without a throughput section."""
    tp = sections.get("throughput", {})
    largest = None
    for n, entry in (tp.get("sizes") or {}).items():
        largest = (f"{int(n):,} samples", entry["throughput_per_s"]["median"])
    for count, entry in (tp.get("local_processes") or {}).items():
        if count == "1" or "throughput_per_s" not in entry:
            continue
        median = entry["throughput_per_s"]["median"]
        if median > (largest[1] if largest else 0):
            largest = (f"{count} processes", median)
    return largest


if __name__ == "__main__":
    from run import main_section

    sys.exit(main_section("throughput"))
