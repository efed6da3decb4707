"""Section ``end_to_end``: the wall time of ``deployjax optimize`` (each system)
and ``deployjax trade``, each from a fresh process with an empty compilation
cache."""

from __future__ import annotations

import sys

import numpy as np
from _common import (
    QUICK_CACHE_NOTE,
    TARGETS,
    deployjax_command,
    empty_cache,
    log,
    parse_json,
    run_process,
    spread,
)
from summary import Rows, fmt, get


def measure(ctx) -> dict:
    """Wall time of ``deployjax optimize`` per system and ``deployjax trade``, each
    from a fresh process with an empty compilation cache (a quick run: the trade
    alone, with the cache it inherits)."""
    command = deployjax_command(ctx)
    repeats = 1 if ctx.quick else 2
    out = {"optimize": {}, "trade": {}}
    if ctx.quick:
        out["note"] = QUICK_CACHE_NOTE
    # A quick run: the trade alone (it optimizes every system).
    systems = () if ctx.quick else ("mortar", "drogue", "rocket")
    runs = [
        (f"optimize --system {s}", ["optimize", "--system", s, "--json"])
        for s in systems
    ]
    runs.append(("trade", ["trade", "--json"]))
    for label, args in runs:
        walls, rcs, summary = [], [], None
        for rep in range(repeats):
            with empty_cache(ctx) as env:
                done = run_process([*command, *args], env)
                walls.append(done["wall_s"])
                rcs.append(done["returncode"])
                parsed = parse_json(done["stdout"])
                if parsed is None:
                    summary = {"error": done["stderr_tail"]}
                    if ctx.quick:
                        raise RuntimeError(f"{label}: {done['stderr_tail']}")
                elif label == "trade":
                    summary = {"recommended": parsed.get("recommended")}
                    if not ctx.quick and rep == repeats - 1:
                        again = run_process([*command, *args], env)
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


def rows(sections: dict) -> list[dict]:
    """The summary table's rows of the end-to-end section."""
    out = Rows()
    add = out.add
    e2e = sections.get("end_to_end", {})
    for system, entry in (e2e.get("optimize") or {}).items():
        add(
            f"`deployjax optimize --system {system}`, "
            + ("warm (quick run)" if e2e.get("note") else "cold"),
            fmt(entry["cold_s"], unit=" s"),
        )
    if get(e2e, "trade", "cold_s"):
        s = e2e["trade"]["cold_s"]
        add(
            "`deployjax trade`, " + ("warm (quick run)" if e2e.get("note") else "cold"),
            fmt(s, unit=" s"),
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
    return out


if __name__ == "__main__":
    from run import main_section

    sys.exit(main_section("end_to_end"))
