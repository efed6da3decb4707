"""Section ``cold_start``: the wall time of ``deployjax simulate --json`` from a
fresh process (empty, warm and no compilation cache), and an in-process breakdown
of its stages."""

from __future__ import annotations

import sys

from _common import (
    HERE,
    QUICK_CACHE_NOTE,
    TARGETS,
    deployjax_command,
    empty_cache,
    parse_json,
    run_process,
    spread,
)
from summary import Rows, fmt

#: The stages of ``deployjax simulate --json``, one by one in a fresh process: the
#: command line's parser, the simulation's trace (what the store saves), its
#: compilation, the run and the result's JSON (the one private name, through
#: ``_common._private``).
_BREAKDOWN = r"""
import json, sys, time
t0 = time.perf_counter()
import jax
t1 = time.perf_counter()
import deployjax as dj
from deployjax.internal import cli_parser, simulate_jit
t2 = time.perf_counter()
cli_parser()
t3 = time.perf_counter()
case = dj.canonical_case(dj.default_case())
kwargs = dict(save_series=True, dynamics=dj.FlightDynamics(), sample_times=None,
              adjoint=dj.REVERSE_MODE)
lowered = simulate_jit.plain.lower(case, **kwargs)  # the trace the store saves
t4 = time.perf_counter()
compiled = lowered.compile()
t5 = time.perf_counter()
result = jax.block_until_ready(compiled(case, **kwargs))
t6 = time.perf_counter()
result.to_json()
t7 = time.perf_counter()
print(json.dumps({"import_jax": t1 - t0, "import_deployjax": t2 - t1,
    "build_parser_and_plugins": t3 - t2, "trace_and_lower": t4 - t3,
    "compile": t5 - t4, "run": t6 - t5, "to_json": t7 - t6}))
"""


def _compilation_cache_dir() -> str | None:
    """This process's JAX compilation cache (turned on by the runner's
    ``deployjax.enable_cache()``), or None when it is off."""
    import jax

    return jax.config.jax_compilation_cache_dir or None


def measure(ctx) -> dict:
    """Wall time of ``deployjax simulate --json`` from a fresh process: an empty
    compilation cache (cold), the same cache again (warm) and the cache off.

    A quick run takes one warm run with the cache it inherits (nothing cold, the
    cache never off: nothing compiles that compiled before), and the breakdown with
    JAX's compilation cache of this process (its compile stage a load)."""
    command = [*deployjax_command(ctx), "simulate", "--json"]
    repeats = 1 if ctx.quick else 3
    breakdown_env = {"DEPLOYJAX_NO_CACHE": "1"}
    if ctx.quick:
        breakdown_env = {"JAX_COMPILATION_CACHE_DIR": _compilation_cache_dir()}
    else:
        run_process([sys.executable, "-c", "import deployjax"])  # the file cache
    cold, warm, off, failures = [], [], [], []
    for _ in range(repeats):
        with empty_cache(ctx) as env:
            for bucket in (warm,) if ctx.quick else (cold, warm):
                done = run_process(command, env)
                if done["returncode"] != 0 or parse_json(done["stdout"]) is None:
                    failures.append(done["stderr_tail"])
                bucket.append(done["wall_s"])
        if not ctx.quick:
            done = run_process(command, {"DEPLOYJAX_NO_CACHE": "1"})
            if done["returncode"] != 0:
                failures.append(done["stderr_tail"])
            off.append(done["wall_s"])
    stages = []
    script = _BREAKDOWN.replace("BENCHMARKS", repr(str(HERE)))
    for _ in range(repeats):
        done = run_process([sys.executable, "-c", script], breakdown_env)
        lines = done["stdout"].strip().splitlines()
        parsed = parse_json(lines[-1]) if lines else None
        if parsed:
            stages.append(parsed)
        else:
            failures.append(done["stderr_tail"])
    breakdown = {
        key: spread([s[key] for s in stages]) for key in (stages[0] if stages else {})
    }
    import_only = [
        run_process([sys.executable, "-c", "import deployjax"])["wall_s"]
        for _ in range(0 if ctx.quick else repeats)  # (a quick run: the breakdown's)
    ]
    if failures and ctx.quick:
        raise RuntimeError("a child failed: " + " | ".join(failures)[-3000:])
    return {
        "command": " ".join(["deployjax", "simulate", "--json"]),
        **({"note": QUICK_CACHE_NOTE} if ctx.quick else {}),
        "cold_s": spread(cold),
        "warm_cache_s": spread(warm),
        "no_cache_s": spread(off),
        "breakdown_no_cache_s": breakdown,
        "python_import_deployjax_process_s": spread(import_only),
        "failures": failures,
    }


def rows(sections: dict) -> list[dict]:
    """The summary table's rows of the cold-start section."""
    out = Rows()
    add = out.add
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
    for label, key in cold_rows if "warm_cache_s" in cold else ():
        s, goal = cold[key], goals.get(key)
        if s.get("median") is None:
            label += " (not measured in a quick run)"
        target = f"<= {goal} s" if goal else ""
        add(label, fmt(s, unit=" s"), target, s["median"], goal, larger=False)
    stages = cold.get("breakdown_no_cache_s") or {}
    for stage, value in stages.items():
        cache = "JAX's cache" if cold.get("note") else "no cache"
        add(f"  stage (in process, {cache}): {stage}", fmt(value, unit=" s"))
    return out


if __name__ == "__main__":
    from run import main_section

    sys.exit(main_section("cold_start"))
