"""How long a user waits for the first answer: every command and public function in
fresh processes, with an empty and a warm cache, beside a peer tool.

Run from the repository root::

    python benchmarks/first_answer.py             # commands, library, peers (~7 min)
    python benchmarks/first_answer.py --suite     # also the test suite, empty and kept cache
    python benchmarks/first_answer.py --skip peer --repeat 5
    python benchmarks/first_answer.py --quick     # a check that it runs (seconds)

Each figure is measured in fresh processes as a user meets it: ``empty`` with a new,
empty ``DEPLOYJAX_CACHE_DIR`` (nothing traced, compiled or stored yet), ``warm``
after one run of the same command has filled it. Warm figures are medians of
``--repeat`` runs (min and max beside). The peer (``peer_aerosandbox.py``, needs
``pip install aerosandbox``) answers ``deployjax minimum --system mortar``'s
question by collocation; its answer must agree with deployjax's to 1e-6. The
Monte-Carlo peer (``montecarlo_peer.py``, needs ``pip install numba``) runs one
round of ``deployjax montecarlo`` beside the Numba loop on the same 100,000
samples (about 2 min; not in a quick run).

Prints a table (measured, target, met?) and writes ``benchmarks/first_answer.json``
(a section left out keeps its figures from the file's previous run). ``--quick``
runs one command with a target of each kind (``QUICK_COMMANDS``), one library
function and the peer at few nodes, each once in a fresh process with the cache it
inherits (warm: no empty-cache figure), and writes nothing unless ``--output``.
Timings on a shared machine vary by tens of percent: compare figures of one run.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

#: (figure, command line after ``deployjax``, warm target s, empty-cache target s).
COMMANDS = (
    # The parser answers without importing JAX (the cache plays no part).
    ("help", ["--help"], 0.5, 0.5),
    ("simulate", ["simulate", "--json"], 1.5, None),
    ("sensitivities", ["sensitivities", "--json"], 3.0, None),
    ("minimum", ["minimum", "--system", "mortar", "--json"], 3.0, 12.0),
    ("optimize", ["optimize", "--system", "drogue", "--json"], 4.0, None),
    ("trade", ["trade", "--json"], 6.0, 20.0),
    ("montecarlo", ["montecarlo", "-n", "100000", "--json"], 4.0, None),
    # The README's first command (no target of its own): the trade with its
    # report's figures, written to a folder of the run's scratch directory.
    ("trade_report", ["trade", "--json", "--report", "REPORT"], None, None),
)

#: A quick run's commands: the three with a part of their own in the table (the
#: help's time, the minimum's answer, the peer's question; the Monte Carlo run's
#: split of its time), the Monte Carlo run one chunk.
QUICK_COMMANDS = {
    "help": ["--help"],
    "minimum": ["minimum", "--system", "mortar", "--json"],
    "montecarlo": ["montecarlo", "-n", "1024", "--json"],
}

#: The first call of a public function in a fresh Python process (target s).
LIBRARY = (
    (
        "minimum_design",
        "optimize.minimum_design(deployjax.default_case(), system='mortar')",
        10.0,
    ),
    (
        "optimize_design",
        "optimize.optimize_design(deployjax.default_case(), system='drogue')",
        5.0,
    ),
)
_LIBRARY_SCRIPT = """
import time, json
start = time.perf_counter()
import deployjax, optimize
deployjax.enable_cache()
imported = time.perf_counter()
result = {call}
done = time.perf_counter()
print(json.dumps({{"import_s": imported - start, "call_s": done - imported,
                   "total_s": done - start}}))
"""
#: Test suite wall time target (s, 2 cores).
SUITE_TARGET = 300.0


def log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def deployjax_command(quick: bool = False) -> list[str]:
    """The installed ``deployjax``; in a quick run (or where none is installed) this
    interpreter's ``python -m deployjax``."""
    found = None if quick else shutil.which("deployjax")
    return [found] if found else [sys.executable, "-m", "deployjax"]


def run(
    argv: list[str], cache: Path | None, timeout: float = 1800
) -> tuple[float, str]:
    """Wall time (s) and stdout of one fresh process using the cache ``cache`` (None:
    the one this process inherits)."""
    env = dict(os.environ)
    if cache is not None:
        env["DEPLOYJAX_CACHE_DIR"] = str(cache)
        env.pop("DEPLOYJAX_NO_CACHE", None)
    start = time.perf_counter()
    done = subprocess.run(
        argv, env=env, capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )
    elapsed = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"{argv} exited {done.returncode}: {done.stderr[-2000:]}")
    return elapsed, done.stdout


def spread(values: list[float]) -> dict:
    return {
        "median": float(np.median(values)),
        "min": float(np.min(values)),
        "max": float(np.max(values)),
        "n": len(values),
    }


def measure_pair(argv: list[str], repeat: int, scratch: Path, quick: bool) -> dict:
    """One run with an empty cache, then ``repeat`` runs with the cache it left (a
    quick run: one run with the inherited cache, as the warm figure)."""
    if quick:
        wall, out = run(argv, None)
        return {"empty_s": None, "warm_s": spread([wall]), "stdout": out}
    cache = Path(tempfile.mkdtemp(dir=scratch))
    empty, out = run(argv, cache)
    warm = [run(argv, cache)[0] for _ in range(repeat)]
    return {"empty_s": empty, "warm_s": spread(warm), "stdout": out}


def section_commands(repeat: int, scratch: Path, quick: bool) -> dict:
    results = {}
    for name, args, _, _ in COMMANDS:
        if quick and name not in QUICK_COMMANDS:
            continue
        args = QUICK_COMMANDS[name] if quick else args
        entry = {"args": args} if quick else {}
        args = [str(scratch / "report") if a == "REPORT" else a for a in args]
        log(f"command: deployjax {' '.join(args)}")
        entry |= measure_pair(
            [*deployjax_command(quick), *args], repeat, scratch, quick
        )
        stdout = entry.pop("stdout")
        out = json.loads(stdout) if "--json" in args else {}
        if name == "montecarlo":  # the run's own split of its wall time
            entry["simulation_rate_per_s"] = out["simulation_rate"]
            entry["run_wall_time_s"] = out["wall_time"]
            entry["run_compile_time_s"] = out["compile_time"]
        if name == "minimum":
            entry["value"] = out["value"]
        results[name] = entry
        empty = "n/a" if entry["empty_s"] is None else f"{entry['empty_s']:.2f} s"
        log(f"  empty {empty}, warm {entry['warm_s']['median']:.2f} s")
    return results


def section_library(repeat: int, scratch: Path, quick: bool) -> dict:
    results = {}
    for name, call, _ in LIBRARY[:1] if quick else LIBRARY:
        log(f"library: {call}")
        script = _LIBRARY_SCRIPT.format(call=call)
        argv = [sys.executable, "-c", script]
        if quick:  # one run, with the inherited cache, as the warm figure
            empty, warm = None, [json.loads(run(argv, None)[1])]
        else:
            cache = Path(tempfile.mkdtemp(dir=scratch))
            empty = json.loads(run(argv, cache)[1])
            warm = [json.loads(run(argv, cache)[1]) for _ in range(repeat)]
        results[name] = {
            "empty": empty,
            "warm_total_s": spread([w["total_s"] for w in warm]),
            "warm_call_s": spread([w["call_s"] for w in warm]),
        }
        log(
            f"  empty {empty and empty['total_s']}, warm {results[name]['warm_total_s']}"
        )
    return results


def section_peer(repeat: int, scratch: Path, commands: dict, quick: bool) -> dict:
    """AeroSandbox's answer and times beside deployjax's, in the same run (a quick
    run: one solve and one re-solve at few nodes, deployjax's re-solves in one
    process with the inherited cache)."""
    try:
        import aerosandbox  # noqa: F401
    except ImportError:
        log("peer: aerosandbox is not installed (pip install aerosandbox): skipped")
        return {"skipped": "aerosandbox is not installed"}
    log("peer: AeroSandbox (fresh processes)")
    peer_runs = []
    peer = [sys.executable, str(HERE / "peer_aerosandbox.py"), "--repeat", "3"]
    if quick:
        peer.append("--quick")
    for _ in range(repeat):
        wall, out = run(peer, scratch)
        peer_runs.append({"process_s": wall, **json.loads(out)})
    log("peer: deployjax minimum_design re-solved in one process")
    script = """
import time, json, deployjax, optimize
deployjax.enable_cache()
case = deployjax.default_case()
optimize.minimum_design(case, system="mortar")
times = []
for _ in range(3):
    start = time.perf_counter()
    design = optimize.minimum_design(case, system="mortar")
    times.append(time.perf_counter() - start)
print(json.dumps({"value": design.value, "resolve_s": times}))
"""
    cache = None if quick else Path(tempfile.mkdtemp(dir=scratch))
    if not quick:
        run([sys.executable, "-c", script], cache)  # fills the cache
    ours = json.loads(run([sys.executable, "-c", script], cache)[1])
    peer_value = peer_runs[0]["value"]
    ours_value = commands.get("minimum", {}).get("value", ours["value"])
    peer_process = spread([r["process_s"] for r in peer_runs])
    peer_resolve = spread([t for r in peer_runs for t in r["resolve_s"]])
    result = {
        "peer_value": peer_value,
        "deployjax_value": ours_value,
        "relative_difference": abs(peer_value - ours_value) / abs(ours_value),
        "peer_process_s": peer_process,
        "peer_resolve_s": peer_resolve,
        "deployjax_resolve_s": spread(ours["resolve_s"]),
    }
    if "minimum" in commands:
        result["ratio_process_warm"] = (
            commands["minimum"]["warm_s"]["median"] / peer_process["median"]
        )
        empty = commands["minimum"]["empty_s"]
        result["ratio_process_empty"] = (
            None if empty is None else empty / peer_process["median"]
        )
    result["ratio_resolve"] = (
        result["deployjax_resolve_s"]["median"] / peer_resolve["median"]
    )
    log(
        f"  AeroSandbox {peer_value:.9f} m/s, deployjax {ours_value:.9f} m/s "
        f"(relative difference {result['relative_difference']:.1e})"
    )
    return result


#: The Monte-Carlo peer's run in a full run of this script: one round of
#: benchmarks/montecarlo_peer.py at this many samples (its own run has 3 rounds).
MONTECARLO_PEER_SAMPLES = 100_000


def section_montecarlo_peer(scratch: Path, quick: bool) -> dict:
    """``deployjax montecarlo`` beside the Numba peer on the same samples (one round
    of ``benchmarks/montecarlo_peer.py``, 1 and 2 processes / threads). Not in a
    quick run (``montecarlo_peer.py --quick`` is that benchmark's own)."""
    if quick:
        log("Monte-Carlo peer: not in a quick run (montecarlo_peer.py --quick)")
        return {"skipped": "not in a quick run"}
    if importlib.util.find_spec("numba") is None:
        log("Monte-Carlo peer: numba is not installed (pip install numba): skipped")
        return {"skipped": "numba is not installed"}
    log(f"Monte-Carlo peer: {MONTECARLO_PEER_SAMPLES} samples, one round")
    output = scratch / "montecarlo_peer.json"
    argv = [sys.executable, str(HERE / "montecarlo_peer.py"), "--rounds", "1"]
    argv += ["--samples", str(MONTECARLO_PEER_SAMPLES), "--output", str(output)]
    run(argv, None)
    figures = json.loads(output.read_text())["samples"][str(MONTECARLO_PEER_SAMPLES)]
    return {
        "samples": MONTECARLO_PEER_SAMPLES,
        **{
            name: figures[name]["median"]
            for name in ("deployjax_1", "peer_1", "deployjax_2", "peer_2")
        },
        "ratio_1": figures["ratio_1"]["median"],
        "ratio_2": figures["ratio_2"]["median"],
        "agreement": figures["agreement"],
    }


def section_suite() -> dict:
    """The suite twice on one cache directory of its own: empty (as after a change
    to deployjax or optimize, whose source keys every stored program), then kept
    from that run (as a rerun, or a change to the tests only, finds it)."""
    runs = {}
    with tempfile.TemporaryDirectory(prefix="deployjax-suite-") as cache:
        for name in ("empty", "kept"):
            log(f"suite: python -m pytest -q ({name} cache)")
            start = time.perf_counter()
            done = subprocess.run(
                [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"],
                cwd=ROOT,
                capture_output=True,
                text=True,
                env={
                    **{
                        k: v for k, v in os.environ.items() if k != "DEPLOYJAX_NO_CACHE"
                    },
                    "DEPLOYJAX_CACHE_DIR": cache,
                },
            )
            runs[name] = {
                "wall_s": time.perf_counter() - start,
                "returncode": done.returncode,
                "summary": done.stdout.strip().splitlines()[-1] if done.stdout else "",
            }
    return runs


def rows(results: dict) -> list[tuple[str, str, str, str]]:
    """(figure, measured, target, met) rows of the table."""

    def seconds(x):
        return "n/a (quick run)" if x is None else f"{x:.2f} s"

    def warm(entry):
        s = entry["warm_s"]
        return f"{s['median']:.2f} s [{s['min']:.2f}-{s['max']:.2f}]"

    def met(value, target):
        if value is None:
            return ""
        return "yes" if value <= target else "NO"

    out = []
    commands = results.get("commands", {})
    for name, args, warm_target, empty_target in COMMANDS:
        if name not in commands:
            continue
        entry = commands[name]
        args = entry.get("args", args)  # (a quick run's)
        label = f"deployjax {' '.join(args)}".replace("REPORT", "DIR")
        out.append(
            (
                f"{label}, warm cache",
                warm(entry),
                f"<= {warm_target:g} s" if warm_target else "",
                met(entry["warm_s"]["median"], warm_target) if warm_target else "",
            )
        )
        out.append(
            (
                f"{label}, empty cache",
                seconds(entry["empty_s"]),
                f"<= {empty_target:g} s" if empty_target else "",
                met(entry["empty_s"], empty_target) if empty_target else "",
            )
        )
        if name == "montecarlo":
            out.append(
                (
                    "  its simulation rate (compilation excluded), warm",
                    f"{entry['simulation_rate_per_s']:.4g} samples/s",
                    "",
                    "",
                )
            )
    for name, _, target in LIBRARY:
        entry = results.get("library", {}).get(name)
        if entry is None:
            continue
        empty = entry["empty"]
        out.append(
            (
                f"first {name}() in a fresh process, empty cache",
                "n/a (quick run)"
                if empty is None
                else f"{empty['total_s']:.2f} s (import {empty['import_s']:.2f})",
                f"<= {target:g} s",
                met(empty and empty["total_s"], target),
            )
        )
        w = entry["warm_total_s"]
        out.append(
            (
                f"first {name}() in a fresh process, warm cache",
                f"{w['median']:.2f} s [{w['min']:.2f}-{w['max']:.2f}]",
                f"<= {target:g} s",
                met(w["median"], target),
            )
        )
    peer = results.get("peer", {})
    if "peer_value" in peer:
        out += [
            (
                "AeroSandbox minimum velocity, fresh process",
                f"{peer['peer_process_s']['median']:.2f} s",
                "",
                "",
            ),
            (
                "AeroSandbox re-solve in the same process",
                f"{peer['peer_resolve_s']['median']:.3f} s",
                "",
                "",
            ),
            (
                "deployjax minimum_design re-solve in the same process",
                f"{peer['deployjax_resolve_s']['median']:.3f} s",
                "",
                "",
            ),
            (
                "answers (m/s): deployjax vs AeroSandbox",
                f"{peer['deployjax_value']:.9f} vs {peer['peer_value']:.9f} "
                f"({peer['relative_difference']:.1e})",
                "<= 1e-6",
                met(peer["relative_difference"], 1e-6),
            ),
        ]
        if "ratio_process_warm" in peer:
            empty = peer["ratio_process_empty"]
            out.append(
                (
                    "time ratio deployjax / AeroSandbox: process warm, empty",
                    f"{peer['ratio_process_warm']:.2f}, "
                    + ("n/a" if empty is None else f"{empty:.2f}"),
                    "",
                    "",
                )
            )
        out.append(
            (
                "time ratio deployjax / AeroSandbox: re-solve",
                f"{peer['ratio_resolve']:.2f}",
                "",
                "",
            )
        )
    mc_peer = results.get("montecarlo_peer", {})
    if "ratio_1" in mc_peer:
        for count in (1, 2):
            unit = "process" if count == 1 else "processes"
            thread = "thread" if count == 1 else "threads"
            out.append(
                (
                    f"Monte Carlo, {mc_peer['samples']:,} samples, deployjax "
                    f"{count} {unit} vs Numba peer {count} {thread}",
                    f"{mc_peer[f'deployjax_{count}']:.3g} vs "
                    f"{mc_peer[f'peer_{count}']:.3g} samples/s "
                    f"(ratio {mc_peer[f'ratio_{count}']:.2f})",
                    ">= 1",
                    "yes" if mc_peer[f"ratio_{count}"] >= 1.0 else "NO",
                )
            )
    suites = results.get("suite", {})
    if "wall_s" in suites:  # a file from before the kept cache: one empty-cache run
        suites = {"empty": suites}
    for name, suite in suites.items():
        out.append(
            (
                f"test suite wall time (python -m pytest -q), {name} cache",
                f"{suite['wall_s']:.0f} s ({suite['summary']})",
                f"<= {SUITE_TARGET:g} s",
                met(suite["wall_s"], SUITE_TARGET),
            )
        )
    return out


def print_table(info: dict, table: list[tuple[str, str, str, str]]) -> None:
    print(
        f"{info['date']}  {info['cpu']}, {info['cores']} cores, jax {info['jax']}, "
        f"python {info['python']}"
    )
    widths = [max(len(row[i]) for row in table) for i in range(4)]
    header = ("figure", "measured", "target", "met")
    widths = [max(w, len(h)) for w, h in zip(widths, header, strict=True)]
    for row in (header, *table):
        print("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)))


def machine() -> dict:
    from importlib.metadata import version

    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "jax": version("jax"),
        "python": platform.python_version(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="warm runs per figure")
    parser.add_argument(
        "--quick",
        action="store_true",
        help="one run per figure of a few commands, warm; writes nothing",
    )
    parser.add_argument(
        "--skip",
        action="append",
        default=[],
        choices=("commands", "library", "peer", "montecarlo_peer"),
        help="leave out a section",
    )
    parser.add_argument("--suite", action="store_true", help="time the test suite")
    parser.add_argument(
        "--output",
        type=Path,
        help="where the figures go (default benchmarks/first_answer.json; a quick run "
        "writes none unless given)",
    )
    args = parser.parse_args()
    output = args.output
    if output is None and not args.quick:
        output = HERE / "first_answer.json"
    repeat = 1 if args.quick else args.repeat
    info = machine()
    # Sections left out keep the figures of the last run (with their own date).
    previous = json.loads(output.read_text()) if output and output.exists() else {}
    results: dict = {
        name: previous[name]
        for name in ("commands", "library", "peer", "montecarlo_peer", "suite")
        if name in previous
    }
    results["machine"] = info
    results["previous_machine"] = previous.get("machine")
    with tempfile.TemporaryDirectory(prefix="deployjax-bench-") as scratch:
        scratch = Path(scratch)
        if "commands" not in args.skip:
            results["commands"] = section_commands(repeat, scratch, args.quick)
        if "library" not in args.skip:
            results["library"] = section_library(repeat, scratch, args.quick)
        if "peer" not in args.skip:
            results["peer"] = section_peer(
                repeat, scratch, results.get("commands", {}), args.quick
            )
        if "montecarlo_peer" not in args.skip:
            results["montecarlo_peer"] = section_montecarlo_peer(scratch, args.quick)
    if args.suite:
        results["suite"] = section_suite()
    table = rows(results)
    results["table"] = [
        dict(zip(("figure", "measured", "target", "met"), r, strict=True))
        for r in table
    ]
    if output:
        output.write_text(json.dumps(results, indent=1) + "\n")
    else:
        log("quick run: nothing written (--output FILE keeps the figures)")
    print_table(info, table)


if __name__ == "__main__":
    main()
