"""Section ``memory``: the peak resident memory of ``deployjax montecarlo -n N
--json`` (the child's own maximum RSS) for N = 10^6 and for one chunk."""

from __future__ import annotations

import sys

from _common import (
    QUICK_CACHE_NOTE,
    TARGETS,
    deployjax_command,
    empty_cache,
    log,
    parse_json,
    run_process,
)
from summary import Rows, get


def measure(ctx) -> dict:
    """Peak resident memory of ``deployjax montecarlo -n N --json`` (the process's
    own maximum RSS, from ``os.wait4``), for N = 10^6 and for one chunk (a quick
    run: two chunks, with the cache it inherits)."""
    command = deployjax_command(ctx)
    n = 2048 if ctx.quick else 1_000_000
    out = {
        "note": f"quick run: n is smaller than 10^6; {QUICK_CACHE_NOTE}"
        if ctx.quick
        else ""
    }
    for label, samples in (("one_chunk", 1024), ("large", n)):
        # An empty cache each: both runs compile (compilation is part of the peak).
        with empty_cache(ctx) as env:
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
            if ctx.quick and not parsed:
                raise RuntimeError(f"montecarlo -n {samples}: {done['stderr_tail']}")
            log(f"  montecarlo -n {samples}: {out[label]['peak_rss_gib']:.2f} GiB")
    out["per_sample_host_bytes"] = (
        (out["large"]["peak_rss_gib"] - out["one_chunk"]["peak_rss_gib"])
        * 2**30
        / max(n - 1024, 1)
    )
    return out


def rows(sections: dict) -> list[dict]:
    """The summary table's rows of the memory section."""
    out = Rows()
    add = out.add
    mem = sections.get("memory", {})
    if get(mem, "large", "peak_rss_gib") is not None:
        large = mem["large"]
        # The CLI's simulation rate (entries before it was renamed: throughput_per_s).
        rate = large.get("simulation_rate_per_s", large.get("throughput_per_s"))
        goal = TARGETS["memory_1e6_gib"]
        add(
            f"peak RSS, `deployjax montecarlo -n {large['samples']:,}`",
            f"{large['peak_rss_gib']:.2f} GiB ({rate or 0:.0f}/s, {large['wall_s']:.0f} s)",
            f"<= {goal} GiB" + (" (at 10^6)" if large["samples"] != 1_000_000 else ""),
            large["peak_rss_gib"] if large["samples"] == 1_000_000 else None,
            goal,
            larger=False,
        )
        add(
            "  one chunk (1,024 samples)", f"{mem['one_chunk']['peak_rss_gib']:.2f} GiB"
        )
    return out


if __name__ == "__main__":
    from run import main_section

    sys.exit(main_section("memory"))
