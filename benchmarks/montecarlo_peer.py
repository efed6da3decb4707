"""Monte Carlo beside a compiled loop: ``deployjax montecarlo`` and the Numba peer
(``benchmarks/peer_numba.py``) on the same samples, interleaved in one run.

Run from the repository root::

    python benchmarks/montecarlo_peer.py                  # 1e5, 1e6 samples, 3 rounds
    python benchmarks/montecarlo_peer.py --samples 100000 --rounds 5
    python benchmarks/montecarlo_peer.py --quick          # 2000 samples, 1 round

The case is the built-in dispersed one (``deployjax montecarlo`` without CASE),
seed 0, each tool at its default tolerances (rtol = atol = 1e-8 in both). For each
sample count, after warm-ups (one ``deployjax montecarlo`` per process count, so
that every timed run finds a warm compilation cache; one peer run per thread count,
so that numba's ``cache=True`` holds the compiled code), each round runs, each in
a fresh process and in this order: deployjax with 1 process, the peer with 1
thread, deployjax with ``--processes 2``, the peer with 2 threads.

The figures are **simulation rates** in samples per second, compilation excluded:
deployjax's is the ``simulation_rate`` its ``--json`` reports (samples over the
run's wall time less its compile-or-load time; the draws, the gather of the
results and, with 2 processes, process 0's view of the whole run included); the
peer's is the samples over the seconds of its batch call (numba's compilation or
cache load, done by a first call on one sample, and the reading of the samples
excluded). The table gives min / median / max over the rounds and the ratio
deployjax / peer (median of the medians; min and max of the pairwise ratios of a
round): above 1, deployjax simulates more deployments per second.

Agreement: the first round's deployjax run (1 process) writes its samples and
results (``--samples FILE.csv``); the peer runs those samples' dispersed values.
Printed: the samples whose status differs, the counts of each failure mode (the
rule of ``tests/reference.py``'s ``reference_monte_carlo``, applied to both
results), the largest relative differences of the deployment time and of the
minimum tension (the latter relative to max(|T_V|, 1 N): near its zero the
tension's relative difference means nothing) and whether the peer's 1- and
2-thread results are bitwise equal.

Writes ``--output`` (default ``benchmarks/montecarlo_peer.json``; a quick run
writes nothing unless given). Needs numba (the ``benchmarks`` extra): without it
the run prints ``{"skipped": ...}`` and exits 1 (0 in a quick run). Timings on a
shared machine vary by tens of percent: compare the figures of one run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import peer_numba  # noqa: E402
from _common import cpu_model, ratio_spread, run_process, spread  # noqa: E402

PEER = HERE / "peer_numba.py"
SEED = 0
#: deployjax's process counts and the peer's thread counts, paired by position.
WORKERS = (1, 2)


def log(message: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


def deployjax_command(quick: bool) -> list[str]:
    """The installed ``deployjax``; in a quick run (or where none is installed) this
    interpreter's ``python -m deployjax``."""
    found = None if quick else shutil.which("deployjax")
    return [found] if found else [sys.executable, "-m", "deployjax"]


def _json(stdout: str):
    """The JSON object a command printed (the last one, whatever came before)."""
    text = stdout.strip()
    try:
        return json.loads(text)
    except ValueError:
        start = text.rfind("\n{")
        return json.loads(text[start + 1 :])


def _checked(argv: list[str], done: dict) -> dict:
    if done["returncode"] != 0:
        raise RuntimeError(
            f"{' '.join(argv)} exited {done['returncode']}: {done['stderr_tail']}"
        )
    return _json(done["stdout"])


def run_deployjax(
    quick: bool, samples: int, processes: int, csv: Path | None = None
) -> dict:
    argv = [
        *deployjax_command(quick),
        "montecarlo",
        "-n",
        str(samples),
        "--seed",
        str(SEED),
        "--json",
        "--processes",
        str(processes),
    ]
    if csv is not None:
        argv += ["--samples", str(csv)]
    done = run_process(argv)
    out = _checked(argv, done)
    return {
        "rate": float(out["simulation_rate"]),
        "wall_time_s": float(out["wall_time"]),
        "compile_time_s": float(out["compile_time"]),
        "process_wall_s": done["wall_s"],
        "failures": {k: v["failures"] for k, v in out["failure_probability"].items()},
        "outcomes": out["outcomes"],
    }


def run_peer(csv: Path, threads: int, results: Path | None = None) -> dict:
    argv = [sys.executable, str(PEER), "--samples", str(csv), "--threads", str(threads)]
    if results is not None:
        argv += ["--results", str(results)]
    done = run_process(argv)
    out = _checked(argv, done)
    out["process_wall_s"] = done["wall_s"]
    return out


def agreement(case: dict, csv: Path, peer_results: Path, other: Path | None) -> dict:
    """The peer's results beside deployjax's on the same samples."""
    header = csv.read_text(encoding="utf-8").split("\n", 1)[0].split(",")
    names = ("status", "deployment_time", "min_tension", "rate_at_end")
    columns = [header.index(name) for name in names]
    status_names = np.loadtxt(
        csv, delimiter=",", skiprows=1, usecols=columns[0], dtype=str, ndmin=1
    )
    values = np.loadtxt(csv, delimiter=",", skiprows=1, usecols=columns[1:], ndmin=2)
    codes = {name: i for i, name in enumerate(peer_numba.STATUS_NAMES)}
    dj = {
        "status": np.array([codes.get(s, -1) for s in status_names]),
        "deployment_time": values[:, 0],
        "min_tension": values[:, 1],
        "rate_at_end": values[:, 2],
    }
    with np.load(peer_results) as f:
        peer = {key: f[key] for key in f.files}
    same = dj["status"] == peer["status"]
    time_rel = np.abs(peer["deployment_time"] - dj["deployment_time"]) / np.abs(
        dj["deployment_time"]
    )
    tension_abs = np.abs(peer["min_tension"] - dj["min_tension"])
    tension_rel = tension_abs / np.maximum(np.abs(dj["min_tension"]), 1.0)
    full = same & (dj["status"] == 0)
    # Relative only at full stretch (a stall's rate is a root, 0: read below as such).
    rate_scale = np.where(full, np.abs(dj["rate_at_end"]), 1.0)
    rate_rel = np.abs(peer["rate_at_end"] - dj["rate_at_end"]) / rate_scale
    out = {
        "samples": int(len(same)),
        "status_differs": int(np.sum(~same)),
        "counts_deployjax": peer_numba.counts(dj, case),
        "counts_peer": peer_numba.counts(peer, case),
        "deployment_time_max_rel": float(time_rel[same].max()),
        "min_tension_max_rel": float(tension_rel[same].max()),
        "min_tension_max_abs_n": float(tension_abs[same].max()),
        "rate_at_full_stretch_max_rel": float(rate_rel[full].max())
        if full.any()
        else None,
        "peer_steps_mean": {
            "accepted": float(peer["accepted"].mean()),
            "rejected": float(peer["rejected"].mean()),
        },
    }
    out["counts_equal"] = out["counts_deployjax"] == out["counts_peer"]
    if other is not None:
        with np.load(other) as f:
            out["peer_threads_bitwise_equal"] = all(
                np.array_equal(f[key], peer[key]) for key in peer
            )
    return out


def measure(args, scratch: Path, samples: int, case: dict) -> dict:
    log(f"{samples} samples: warm-ups")
    warm_csv = scratch / "warm.csv"
    for processes in WORKERS:
        run_deployjax(
            args.quick,
            min(samples, 2048),
            processes,
            warm_csv if processes == 1 else None,
        )
    for threads in WORKERS:
        run_peer(warm_csv, threads)
    csv = scratch / f"samples_{samples}.csv"
    rates: dict[str, list] = {f"deployjax_{w}": [] for w in WORKERS}
    rates |= {f"peer_{w}": [] for w in WORKERS}
    runs: list[dict] = []
    peer_files = {w: scratch / f"peer_{samples}_{w}.npz" for w in WORKERS}
    for r in range(args.rounds):
        for w in WORKERS:
            first = r == 0 and w == 1
            dj = run_deployjax(args.quick, samples, w, csv if first else None)
            log(
                f"  round {r + 1}: deployjax --processes {w}: {dj['rate']:.4g} samples/s"
            )
            peer = run_peer(csv, w, peer_files[w] if r == 0 else None)
            log(f"  round {r + 1}: peer, {w} thread(s): {peer['rate']:.4g} samples/s")
            rates[f"deployjax_{w}"].append(dj["rate"])
            rates[f"peer_{w}"].append(peer["rate"])
            runs.append({"round": r + 1, "workers": w, "deployjax": dj, "peer": peer})
    out = {name: spread(values) for name, values in rates.items()}
    for w in WORKERS:
        out[f"ratio_{w}"] = ratio_spread(rates[f"deployjax_{w}"], rates[f"peer_{w}"])
    out["agreement"] = agreement(case, csv, peer_files[1], peer_files[2])
    out["runs"] = runs
    return out


def table(results: dict) -> list[tuple[str, str, str, str]]:
    rows = []
    for samples, entry in results["samples"].items():
        n = f"{int(samples):,}"
        for w in WORKERS:
            unit = "process" if w == 1 else "processes"
            thread = "thread" if w == 1 else "threads"
            for name, key in (
                (f"deployjax montecarlo, {w} {unit}", f"deployjax_{w}"),
                (f"numba peer, {w} {thread}", f"peer_{w}"),
            ):
                s = entry[key]
                rows.append(
                    (
                        f"{name}, {n} samples (samples/s)",
                        f"{s['min']:.4g}",
                        f"{s['median']:.4g}",
                        f"{s['max']:.4g}",
                    )
                )
            s = entry[f"ratio_{w}"]
            rows.append(
                (
                    f"ratio deployjax / peer, {w} {unit} / {thread}, {n} samples",
                    f"{s['min']:.3g}",
                    f"{s['median']:.3g}",
                    f"{s['max']:.3g}",
                )
            )
    return rows


def print_report(results: dict) -> None:
    rows = table(results)
    width = max(len(r[0]) for r in rows)
    print(f"deployjax montecarlo vs the Numba peer ({results['machine']['cpu_model']})")
    print(f"{'figure':<{width}}  {'min':>9}  {'median':>9}  {'max':>9}")
    for figure, low, median, high in rows:
        print(f"{figure:<{width}}  {low:>9}  {median:>9}  {high:>9}")
    for samples, entry in results["samples"].items():
        a = entry["agreement"]
        rate = a["rate_at_full_stretch_max_rel"]
        print(f"agreement on the same {int(samples):,} samples:")
        print(f"  status differs: {a['status_differs']} samples")
        print(
            f"  failure counts equal: {a['counts_equal']} "
            f"(deployjax {a['counts_deployjax']}; peer {a['counts_peer']})"
        )
        print(
            f"  max rel. difference: deployment time {a['deployment_time_max_rel']:.2e}, "
            f"min tension {a['min_tension_max_rel']:.2e} (of max(|T_V|, 1 N); "
            f"{a['min_tension_max_abs_n']:.2e} N), rate at full stretch "
            f"{'-' if rate is None else f'{rate:.2e}'}"
        )
        print(
            f"  peer steps per deployment: {a['peer_steps_mean']['accepted']:.1f} "
            f"accepted, {a['peer_steps_mean']['rejected']:.1f} rejected; 1 and 2 "
            f"threads bitwise equal: {a.get('peer_threads_bitwise_equal')}"
        )


def machine() -> dict:
    from importlib.metadata import version

    return {
        "cpu_model": cpu_model(),
        "cores": os.cpu_count(),
        "cores_available": len(os.sched_getaffinity(0))
        if hasattr(os, "sched_getaffinity")
        else os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": version("numba"),
        "deployjax": version("deployjax"),
        "jax": version("jax"),
        "load_average_at_start": list(os.getloadavg()),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=" ".join(__doc__.split("\n\n")[0].split()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="\n".join(__doc__.splitlines()[2:9]),
    )
    parser.add_argument(
        "--samples",
        type=int,
        nargs="+",
        help="sample counts (default 100000 1000000; quick: 2000)",
    )
    parser.add_argument("--rounds", type=int, default=3, help="rounds (default 3)")
    parser.add_argument(
        "--quick", action="store_true", help="2000 samples, 1 round, writes nothing"
    )
    parser.add_argument(
        "--output",
        type=Path,
        help="the JSON's path (default benchmarks/montecarlo_peer.json; a quick run "
        "writes none unless given)",
    )
    args = parser.parse_args(argv)
    if peer_numba.numba is None:
        log("numba is not installed (pip install numba): skipped")
        print(json.dumps({"skipped": "numba is not installed"}))
        return 0 if args.quick else 1
    if args.quick:
        args.rounds = 1
    sample_counts = args.samples or ([2000] if args.quick else [100_000, 1_000_000])
    output = args.output
    if output is None and not args.quick:
        output = HERE / "montecarlo_peer.json"
    case = tomllib.loads(peer_numba.DISPERSED_CASE.read_text())
    start = time.perf_counter()
    results: dict = {
        "machine": machine(),
        "case": "deployjax/cases/dispersed.toml (built-in dispersed case)",
        "seed": SEED,
        "rounds": args.rounds,
        "order": "per round: deployjax 1 process, peer 1 thread, deployjax 2 "
        "processes, peer 2 threads; each a fresh process",
        "samples": {},
    }
    with tempfile.TemporaryDirectory(prefix="deployjax-mcpeer-") as scratch:
        for samples in sample_counts:
            results["samples"][str(samples)] = measure(
                args, Path(scratch), samples, case
            )
    results["wall_s"] = time.perf_counter() - start
    results["machine"]["load_average_at_end"] = list(os.getloadavg())
    results["table"] = [
        dict(zip(("figure", "min", "median", "max"), r, strict=True))
        for r in table(results)
    ]
    print_report(results)
    print(f"wall time {results['wall_s']:.0f} s")
    if output:
        output.write_text(json.dumps(results, indent=1) + "\n")
        log(f"wrote {output}")
    else:
        log("quick run: nothing written (--output FILE keeps the figures)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
