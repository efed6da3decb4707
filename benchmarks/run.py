"""deployjax benchmarks: speed and scale, side by side with the classic approach.

Run from the repository root::

    python benchmarks/run.py            # everything (about 11 min on a 2-core CPU)
    python benchmarks/run.py --quick    # every section, smallest sizes: a check
    python benchmarks/run.py --skip memory --skip end_to_end
    python benchmarks/run.py --only latency   # or: python benchmarks/latency.py

Prints a table (measured, target, met?) and writes ``benchmarks/results.json``,
keeping one entry per device ("cpu: <model>", "gpu: <card>"): a run replaces only
its own device's entry, so a GPU run lands beside the CPU ones. ``--quick`` runs
every section with the smallest sizes and one repeat, children with the caches
this process inherits (warm after a first run: a check that the benchmarks still
run, in seconds per section, not figures to keep) and writes nothing unless
``--output`` is given. The exit status is 1 when a section failed. Every figure is a
median with its spread (min, max, quartiles) and the number of repeats. Timings
on a shared machine are noisy; ratios measured in one run are what count.

Sections (names for ``--skip``): latency, cold_start, throughput, scipy, gradient,
end_to_end, memory, flops, levers. Nothing here needs a GPU; on one, JAX uses it.

This file is the runner; each section is a module beside it (``latency.py``,
``cold_start.py``, ``throughput.py``, ``scipy_peer.py``, ``gradient.py``,
``end_to_end.py``, ``memory.py``, ``flops.py``, ``levers.py``) with ``measure(ctx)``
(the section's JSON) and ``rows(sections)`` (its lines of the table); shared
helpers are in ``_common.py`` and the table's in ``summary.py``. Each section
module runs alone too (``python benchmarks/latency.py [--quick]``: ``--only``).
"""

from __future__ import annotations

import argparse
import datetime
import json
import resource
import sys
import time
import traceback
from pathlib import Path

import cold_start
import end_to_end
import flops
import gradient
import latency
import levers
import memory
import scipy_peer
import throughput
from _common import HERE, TARGETS, device_key, log, machine_info
from summary import print_table

#: The sections in the order they run (and appear in the table and the JSON):
#: name (for ``--skip`` and results.json) -> module.
SECTIONS = {
    "latency": latency,
    "cold_start": cold_start,
    "throughput": throughput,
    "scipy": scipy_peer,
    "gradient": gradient,
    "end_to_end": end_to_end,
    "memory": memory,
    "flops": flops,
    "levers": levers,
}


def summary_rows(sections: dict) -> list[dict]:
    """The table's rows: each section module's, in the order of SECTIONS."""
    return [row for module in SECTIONS.values() for row in module.rows(sections)]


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
    parser.add_argument(
        "--only",
        action="append",
        default=[],
        help="run only these sections (the others count as skipped)",
    )
    parser.add_argument(
        "--output",
        help="where the results go (default benchmarks/results.json; a quick run "
        "writes none unless given)",
    )
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument(
        "--worker-max-steps", type=int, nargs="+", help=argparse.SUPPRESS
    )
    parser.add_argument("--worker-chunk", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--worker-samples", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--worker-repeats", type=int, default=2, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    import deployjax

    # The benchmarks time deployjax as its command line runs: programs kept on disk
    # (DEPLOYJAX_NO_CACHE=1 turns it off, as for the command line).
    deployjax.enable_cache()

    if args.worker == "processes":
        print(
            json.dumps(
                throughput.worker_processes(args.worker_samples, args.worker_repeats)
            )
        )
        return 0
    if args.worker == "throughput":
        print(
            json.dumps(
                levers.worker_throughput(
                    args.worker_max_steps,
                    args.worker_chunk,
                    args.worker_samples,
                    args.worker_repeats,
                )
            )
        )
        return 0
    skip, only = (
        {name.strip() for item in items for name in item.split(",") if name.strip()}
        for items in (args.skip, args.only)
    )
    unknown = (skip | only) - set(SECTIONS)
    if unknown:
        parser.error(
            f"unknown sections {sorted(unknown)}; choose from {', '.join(SECTIONS)}"
        )
    if only:
        skip |= set(SECTIONS) - only
    output = args.output
    if output is None and not args.quick:
        output = str(HERE / "results.json")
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
            sections[name] = SECTIONS[name].measure(ctx)
        except Exception as error:  # noqa: BLE001 - one section's failure is reported
            sections[name] = {
                "error": f"{type(error).__name__}: {error}",
                "traceback": traceback.format_exc()[-3000:],
            }
            log(f"{name} failed: {type(error).__name__}: {error}")
        sections[name]["section_wall_s"] = time.perf_counter() - start
        log(f"{name} done in {sections[name]['section_wall_s']:.0f} s")
    failed = [name for name, section in sections.items() if "error" in section]
    key = device_key(info) + (" [quick]" if args.quick else "")
    # Skipped sections keep their figures from this device's previous entry.
    previous = _previous_entry(Path(output), key) if output else {}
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
    if output:
        write_results(Path(output), key, entry)
        log(f"wrote {output} (entry {key!r})")
    else:
        log("quick run: no results written (--output FILE keeps them)")
    if failed:
        log(f"failed sections: {', '.join(failed)}")
    return 1 if failed else 0


def main_section(name: str) -> int:
    """``python benchmarks/NAME.py [options]``: the runner with ``--only NAME``."""
    return main(["--only", name, *sys.argv[1:]])


if __name__ == "__main__":
    sys.exit(main())
