"""Section ``latency``: one deployment's latency of ``simulate`` after
compilation (with and without the saved series)."""

from __future__ import annotations

import sys
import time

from _common import spread, timed
from summary import Rows, fmt


def measure(ctx) -> dict:
    """Single deployment latency of ``simulate`` after compilation."""
    import jax

    import deployjax as dj

    case = dj.default_case()
    repeats = 2 if ctx.quick else 100
    start = time.perf_counter()
    result = jax.block_until_ready(dj.simulate(case))
    first = time.perf_counter() - start
    full = timed(lambda: dj.simulate(case), repeats)
    jax.block_until_ready(dj.simulate(case, save_series=False))
    lean = timed(lambda: dj.simulate(case, save_series=False), repeats)
    return {
        "case": "default (mortar)",
        "first_call_s": first,
        "simulate_s": spread(full),
        "simulate_no_series_s": spread(lean),
        "accepted_steps": int(result.num_steps),
        "status": dj.status_name(result.status),
    }


def rows(sections: dict) -> list[dict]:
    """The summary table's rows of the latency section."""
    out = Rows()
    add = out.add
    lat = sections.get("latency", {})
    if lat.get("simulate_s"):
        add(
            "simulate latency, compiled (default case)",
            fmt(lat.get("simulate_s"), 1e3, " ms"),
        )
        add("  same, save_series=False", fmt(lat["simulate_no_series_s"], 1e3, " ms"))
    return out


if __name__ == "__main__":
    from run import main_section

    sys.exit(main_section("latency"))
