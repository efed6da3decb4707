"""What a gradient costs: `deployjax.gradient` (forward mode, one tangent per
parameter in one batched solve, a stored program) and ``jax.value_and_grad``
(reverse mode, diffrax's checkpointed loop) over the value alone, per result of
the default case, measured interleaved in one process; and the README's Python
example in a fresh process with the cache a first run left.

Each *program* is compiled once and timed in blocks of 10 calls, the programs
taking turns (so that load on a shared machine hits all alike):

* ``value``: the result and the run's status, ``simulate_case(case)``'s jitted
  (the parameters as one array, as the gradient takes them): what the gradient's
  program returns besides the derivatives;
* ``gradient``: the stored program behind ``deployjax.gradient`` (value, the
  derivatives with respect to every parameter the simulation reads, status);
* ``reverse``: ``jax.jit(jax.value_and_grad(...))`` of the same function.

Each program's tracing plus lowering and its compilation are timed apart. The
calls *as a user makes them* (``deployjax.gradient(case, output)`` against
``deployjax.simulate(case)``, host work included) are timed the same way. The
derivatives of the two modes are compared (largest relative difference).

Run ``python benchmarks/gradient_cost.py [--outputs a,b] [--reverse a,b]
[--repeat N] [--json FILE]``; prints a table and writes
``benchmarks/gradient_cost.json``. Reverse mode compiles for about 40 s per
result on 2 cores: by default only for ``min_tension``, ``snatch_load`` and
``opening_load``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import machine_info, ratio_spread, spread

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def _programs(case, paths, output, reverse: bool) -> tuple[dict, dict]:
    """The compiled programs of one result and their (trace + lower, compile)."""
    import jax

    import deployjax as dj
    from deployjax.internal import BoundCalls, value_and_gradient_program

    def value(values):
        designed = dj.set_parameters(case, dict(zip(paths, values, strict=True)))
        run = dj.simulate_case(designed, save_series=False)
        return getattr(run, output), dj.status_code(run.status)

    functions = {"value": value}
    if reverse:
        functions["reverse"] = jax.value_and_grad(value, has_aux=True)
    values = _values(case, paths)
    programs, seconds = {}, {}
    for name, fn in functions.items():
        start = time.perf_counter()
        lowered = jax.jit(fn).lower(values)
        traced = time.perf_counter() - start
        programs[name] = lowered.compile()
        seconds[name] = {
            "trace_and_lower_s": traced,
            "compile_s": time.perf_counter() - start - traced,
        }
    bound = BoundCalls(value_and_gradient_program, case, paths, output)
    start = time.perf_counter()
    jax.block_until_ready(bound(values))  # found in the store, or traced and compiled
    seconds["gradient"] = {"first_call_s": time.perf_counter() - start}
    programs["gradient"] = bound
    return programs, seconds


def _values(case, paths):
    import jax.numpy as jnp

    import deployjax as dj

    every = dj.parameter_paths(case)
    return jnp.asarray([float(every[p]) for p in paths])


def _interleaved(functions: dict, repeats: int, block: int = 10) -> dict:
    """{name: [seconds per call]}: each entry the mean of ``block`` calls."""
    import jax

    times: dict[str, list[float]] = {name: [] for name in functions}
    for _ in range(repeats):
        for name, fn in functions.items():
            start = time.perf_counter()
            for _ in range(block):
                jax.block_until_ready(fn())
            times[name].append((time.perf_counter() - start) / block)
    return times


def measure_output(case, paths, output: str, reverse: bool, repeats: int) -> dict:
    """The programs of one result, timed interleaved; the two modes compared."""
    programs, seconds = _programs(case, paths, output, reverse)
    values = _values(case, paths)
    times = _interleaved(
        {name: (lambda p=p: p(values)) for name, p in programs.items()}, repeats
    )
    value, derivatives, _ = programs["gradient"](values)
    entry = {
        "value": float(value),
        "compile": seconds,
        "time_s": {name: spread(t) for name, t in times.items()},
        "ratio_gradient": ratio_spread(times["gradient"], times["value"]),
    }
    if reverse:
        reverse_derivatives = programs["reverse"](values)[1]
        forward, backward = np.asarray(derivatives), np.asarray(reverse_derivatives)
        scale = np.maximum(np.abs(backward), 1e-300)
        entry["ratio_reverse"] = ratio_spread(times["reverse"], times["value"])
        entry["largest_relative_difference_of_the_modes"] = float(
            np.max(
                np.where(backward == forward, 0.0, np.abs(forward - backward) / scale)
            )
        )
    return entry


def measure_calls(case, outputs, repeats: int) -> dict:
    """``deployjax.gradient(case, output)`` and ``deployjax.simulate(case)`` as a
    user calls them (host work included), interleaved."""
    import deployjax as dj

    functions = {"simulate": lambda: dj.simulate(case).min_tension}
    for output in outputs:
        functions[f"gradient:{output}"] = lambda o=output: dj.gradient(case, o).value
    for fn in functions.values():
        fn()
    times = _interleaved(functions, repeats, block=5)
    return {
        "time_s": {name: spread(t) for name, t in times.items()},
        **{
            f"ratio_{name}": ratio_spread(t, times["simulate"])
            for name, t in times.items()
            if name != "simulate"
        },
    }


def readme_example() -> str:
    """The README's Python example (its first ``python`` block)."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    found = re.search(r"```python\n(.*?)```", text, re.S)
    if found is None:
        raise SystemExit("README.md has no python block")
    return found.group(1)


def measure_readme(runs: int = 3) -> dict:
    """The README example in fresh processes on one cache directory of its own:
    the first run fills it, the next ones are what a user meets after."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "DEPLOYJAX_CACHE_DIR": cache}
        walls, outputs = [], []
        for _ in range(runs):
            start = time.perf_counter()
            done = subprocess.run(
                [sys.executable, "-c", readme_example()],
                env=env,
                capture_output=True,
                text=True,
                cwd=ROOT,
            )
            walls.append(time.perf_counter() - start)
            if done.returncode != 0:
                raise SystemExit(f"the README example failed:\n{done.stderr}")
            outputs.append(done.stdout.strip().splitlines())
    return {
        "empty_cache_s": walls[0],
        "warm_s": spread(walls[1:]),
        "printed": outputs[-1],
    }


def _row(name: str, entry: dict) -> str:
    compile_s = entry["compile"]
    reverse = entry.get("ratio_reverse")
    return (
        f"{name:<24} {entry['time_s']['value']['median'] * 1e3:8.3f} ms "
        f"{entry['ratio_gradient']['median']:6.2f}x "
        + (
            f"{reverse['median']:6.2f}x "
            f"{compile_s['reverse']['trace_and_lower_s']:5.1f} s "
            f"{entry['largest_relative_difference_of_the_modes']:9.1e}"
            if reverse
            else "     -        -          -"
        )
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--outputs", help="comma-separated results (default: all)")
    parser.add_argument(
        "--reverse",
        default="min_tension,snatch_load,opening_load",
        help="results also differentiated in reverse mode",
    )
    parser.add_argument("--repeat", type=int, default=30)
    parser.add_argument("--no-readme", action="store_true")
    parser.add_argument("--json", type=Path, default=HERE / "gradient_cost.json")
    args = parser.parse_args(argv)

    import deployjax as dj
    from deployjax.internal import reported_paths

    dj.enable_cache()
    case = dj.canonical_case(dj.default_case().without_study_settings())
    paths = reported_paths(case)
    everything = dj.differentiable_outputs(case)
    outputs = args.outputs.split(",") if args.outputs else list(everything)
    reverse = set(args.reverse.split(",")) if args.reverse else set()
    report: dict = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": machine_info(),
        "case": "the default case",
        "parameters": len(paths),
        "outputs": {},
    }
    print(
        f"{'result':<24} {'value':>11} {'gradient/value':>7} {'reverse/value':>7} "
        "reverse trace  modes differ"
    )
    for output in outputs:
        entry = measure_output(case, paths, output, output in reverse, args.repeat)
        report["outputs"][output] = entry
        print(_row(output, entry), flush=True)
    report["calls"] = measure_calls(case, outputs[:1], args.repeat)
    print(
        f"deployjax.gradient(case, {outputs[0]!r}) / deployjax.simulate(case), as "
        f"called: {report['calls'][f'ratio_gradient:{outputs[0]}']['median']:.2f}x"
    )
    if not args.no_readme:
        report["readme_example"] = measure_readme()
        readme = report["readme_example"]
        print(
            f"README example, fresh process: {readme['empty_cache_s']:.1f} s with an "
            f"empty cache, {readme['warm_s']['median']:.2f} s warm"
        )
    args.json.write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
