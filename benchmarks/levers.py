"""Section ``levers``: the issue's levers, measured with the library's public
settings: max_steps, chunk size, host devices and XLA CPU flags (in subprocesses,
``run.py --worker throughput``: :func:`worker_throughput`), the compile time
against max_steps, reverse-mode checkpoints, float32 and the persistent cache."""

from __future__ import annotations

import os
import sys
import tempfile
import time

import numpy as np
from _common import (
    RUNNER,
    deployjax_command,
    dispersed_case,
    jitted,
    log,
    parse_json,
    ratio_spread,
    run_process,
    spread,
    with_max_steps,
)
from gradient import gradient_problem, time_compiled
from summary import Rows, fmt, get

#: The XLA CPU flags measured (section key, XLA_FLAGS), each in a worker.
_XLA_FLAG_LEVERS = (
    ("xla_cpu_use_thunk_runtime_false", "--xla_cpu_use_thunk_runtime=false"),
    ("xla_cpu_enable_fast_math", "--xla_cpu_enable_fast_math=true"),
)


def worker_throughput(max_steps_list, chunk: int, samples: int, repeats: int):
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


def _stopwatch():
    """``lap(label)`` logs the time since the previous lap (or the start)."""
    last = [time.perf_counter()]

    def lap(label: str) -> None:
        now = time.perf_counter()
        log(f"  {label}: {now - last[0]:.1f} s")
        last[0] = now

    return lap


def _run_worker(flags: str, max_steps_list, chunk, samples, repeats) -> dict:
    argv = [sys.executable, str(RUNNER), "--worker", "throughput"]
    argv += ["--worker-max-steps", *map(str, max_steps_list)]
    argv += ["--worker-chunk", str(chunk), "--worker-samples", str(samples)]
    argv += ["--worker-repeats", str(repeats)]
    done = run_process(argv, {"XLA_FLAGS": flags or None}, timeout=1800)
    parsed = (
        parse_json(done["stdout"].strip().splitlines()[-1]) if done["stdout"] else None
    )
    return parsed or {"error": done["stderr_tail"]}


def measure(ctx) -> dict:
    """Levers from the issue, measured with the library's public settings (no
    library change): max_steps, chunk size, host devices, XLA CPU flags, the
    reverse-mode checkpoints, float32, and the compile time of max_steps. A quick
    run takes one value of each sweep (max_steps 64, chunk 1024: one program) and
    of the subprocesses the baseline alone (the others are the same worker with
    other XLA flags), and leaves out reverse mode (its program takes minutes to
    compile on a 2-core CPU) and the persistent cache's cold runs."""
    import diffrax
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    import deployjax as dj
    from deployjax import canonical_case

    case = dispersed_case()
    n = 1024 if ctx.quick else 8192
    repeats = 1 if ctx.quick else 2
    out = {"samples": n}
    lap = _stopwatch()
    if ctx.quick:
        out["note"] = (
            "quick run: one value of each sweep, one worker (no XLA flags), no "
            "reverse mode, no cold runs"
        )

    # max_steps: a batch saves no step (the minimum of T_V is tracked in the solver
    # state, deployjax/_tracking.py), so the cost per step should not depend on
    # max_steps any more; before, every while iteration under vmap selected the
    # max_steps-long saved-step buffers of every lane.
    dj.monte_carlo(case, 1024, seed=99)
    default = dj.monte_carlo(case, n, seed=1)
    sweep = {}
    for max_steps in (64,) if ctx.quick else (32, 64, 128, 256):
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

    lap("max_steps")

    # Chunk size (at max_steps 64, as before the tracker, for comparison).
    c64 = with_max_steps(case, 64)
    chunks = {}
    for chunk in (1024,) if ctx.quick else (256, 4096):
        dj.monte_carlo(c64, chunk, seed=99, chunk_size=chunk)
        rates = []
        for _ in range(repeats):
            start = time.perf_counter()
            dj.monte_carlo(c64, max(n, chunk), seed=1, chunk_size=chunk)
            rates.append(max(n, chunk) / (time.perf_counter() - start))
        chunks[str(chunk)] = {"throughput_per_s": spread(rates)}
    out["chunk_size_at_max_steps_64"] = chunks

    lap("chunk size")

    # Separate processes: host devices and XLA CPU flags (set before JAX starts).
    if jax.devices()[0].platform == "cpu":
        cores = os.cpu_count() or 1
        out["subprocess_baseline"] = _run_worker("", [64], 1024, n, repeats)
        # (Not in a quick run: a program on several devices is not stored, so the
        # worker traces and compiles it every time.)
        if not ctx.quick:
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
        for key, flags in () if ctx.quick else _XLA_FLAG_LEVERS:
            out[key] = _run_worker(flags, [64], 1024, n, repeats)
        if ctx.quick and "error" in out["subprocess_baseline"]:
            raise RuntimeError(f"worker: {out['subprocess_baseline']['error']}")

    lap("subprocesses")

    # Compile time of simulate against max_steps (the CLI's function, fresh jit).
    compile_times = {}
    for max_steps in (64,) if ctx.quick else (64, 1024):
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

    lap("compile time")

    # Reverse mode with as many checkpoints as steps, at max_steps 64.
    if not ctx.quick:
        small = canonical_case(
            with_max_steps(dj.default_case(), 64).without_study_settings()
        )
        adjoint = diffrax.RecursiveCheckpointAdjoint(checkpoints=64)
        _, _, lagrangian = gradient_problem(small, adjoint, dj.FORWARD_MODE)
        v = jnp.asarray(float(dj.get_parameter(small, "mortar.ejection_velocity")))
        compile_s, times = time_compiled(
            {
                "value": jax.jit(lambda v: lagrangian(v)),
                "reverse_value_and_grad": jax.jit(
                    jax.value_and_grad(lambda v: lagrangian(v))
                ),
            },
            v,
            20,
        )
        out["reverse_mode_max_steps_64_checkpoints_64"] = {
            "compile_s": compile_s,
            "time_s": {k: spread(t) for k, t in times.items()},
            "ratio": ratio_spread(times["reverse_value_and_grad"], times["value"]),
        }

    lap("reverse mode")

    # float32: the case's leaves cast to float32, solved at rtol = atol = 1e-5.
    try:
        data = dj.case_to_dict(dj.default_case())
        data["simulation"].update(rtol=1e-5, atol=1e-5, max_steps=64)
        c32 = jax.tree.map(
            lambda leaf: jnp.asarray(leaf, jnp.float32),
            canonical_case(dj.case_from_dict(data)),
        )
        r = jitted(
            ctx,
            lambda c: dj.simulate_case(c, save_series=False),
            "levers.float32",
            eqx.filter_jit,
        )(c32)
        out["float32"] = {"deployment_time": float(r.deployment_time)}
    except Exception as error:  # noqa: BLE001 - recorded, not raised
        out["float32"] = {"error": f"{type(error).__name__}: {str(error)[:300]}"}

    lap("float32")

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


def rows(sections: dict) -> list[dict]:
    """The summary table's rows of the levers section."""
    out = Rows()
    add = out.add
    lv = sections.get("levers", {})
    for max_steps, entry in (lv.get("max_steps") or {}).items():
        add(
            f"lever: max_steps {max_steps}, chunk 1024",
            fmt(entry["throughput_per_s"], unit="/s"),
        )
    hd = get(lv, "host_devices", "result")
    if isinstance(hd, dict):
        for key in ("64", "1024"):
            if key in hd:
                add(
                    f"lever: {hd['devices']} host devices, max_steps {key}",
                    fmt(hd[key]["throughput_per_s"], unit="/s"),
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
        if get(lv, key, "64"):
            add(label, fmt(lv[key]["64"]["throughput_per_s"], unit="/s"))
    for label, entry in (lv.get("optimize_drogue_persistent_cache") or {}).items():
        add(
            f"lever: `optimize --system drogue` {label}: cold | second run",
            f"{entry['cold_s']:.3g} s | {entry['warm_cache_s']:.3g} s",
        )
    rm = lv.get("reverse_mode_max_steps_64_checkpoints_64")
    if rm:
        add(
            "lever: reverse mode, max_steps 64, 64 checkpoints",
            fmt(rm["ratio"], unit="x", iqr=True),
        )
    return out


if __name__ == "__main__":
    from run import main_section

    sys.exit(main_section("levers"))
