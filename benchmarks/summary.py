"""The summary table of ``benchmarks/run.py``: each section module's ``rows``
builds its lines with :class:`Rows`; :func:`print_table` prints them.

Run alone, ``python benchmarks/summary.py [FILE ...]`` prints the tables kept in
``benchmarks/results.json`` (one per device) and ``benchmarks/first_answer.json``
(or in the FILEs given) without measuring anything; ``--quick`` changes nothing (it
is as quick as it gets), for the runner's and the tests' sake.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


class Rows(list):
    """Table rows (dicts: figure, measured, target, met), added in order."""

    def add(self, figure, measured, target="", value=None, goal=None, larger=True):
        met = ""
        if value is not None and goal is not None:
            met = "yes" if (value >= goal if larger else value <= goal) else "NO"
        self.append(
            {"figure": figure, "measured": measured, "target": target, "met": met}
        )


def fmt(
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


def get(d, *keys):
    """``d[k1][k2]...``, or None where a key or a level is missing."""
    for key in keys:
        if not isinstance(d, dict) or key not in d:
            return None
        d = d[key]
    return d


def print_table(info: dict, rows: list[dict], quick: bool) -> None:
    print()
    print(
        f"deployjax benchmarks{' (--quick)' if quick else ''}: {info['cpu_model']}, "
        f"{info['cores']} cores, {info['memory_gib']} GiB; JAX {info['jax']} on "
        f"{info['platform']} ({info['device_kind']}); load at start "
        f"{', '.join(f'{x:.2f}' for x in info['load_average_at_start'])}"
    )
    _print_rows(rows)


def _print_rows(rows: list[dict]) -> None:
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


def print_file(path: Path) -> int:
    """Print the tables of a results file of ``run.py`` or ``first_answer.py``;
    returns how many it printed."""
    data = json.loads(path.read_text())
    printed = 0
    for key, entry in (data.get("devices") or {}).items():
        print(f"{path.name}, {key}, {entry.get('date')}: {entry.get('command')}")
        print_table(entry["machine"], entry["summary"], entry.get("quick", False))
        print()
        printed += 1
    if "table" in data:
        machine = data.get("machine") or {}
        print(f"{path.name}, {machine.get('date')}: {machine.get('cpu')}")
        _print_rows(data["table"])
        print()
        printed += 1
    return printed


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Print the kept benchmark tables.")
    parser.add_argument("files", nargs="*", type=Path, help="results files")
    parser.add_argument("--quick", action="store_true", help="(no difference)")
    args = parser.parse_args(argv)
    files = args.files or [HERE / "results.json", HERE / "first_answer.json"]
    printed = sum(print_file(path) for path in files if path.exists())
    if not printed:
        print("no benchmark tables found in " + ", ".join(map(str, files)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
