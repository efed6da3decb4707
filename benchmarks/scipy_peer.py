"""Section ``scipy``: the classic loop (``solve_ivp`` per sample, in
``benchmarks/classic.py``) at deployjax's accuracy: its errors against a tight
DOP853 reference, the matched tolerance and its throughput."""

from __future__ import annotations

import sys
import time

import numpy as np
from _common import TARGETS, dispersed_case, spread
from summary import Rows, fmt
from throughput import largest_throughput


def _sample_dicts(case, count: int, seed: int = 0):
    """Case-file dicts of samples 0 .. count - 1 (what monte_carlo simulates)."""
    import deployjax as dj

    values = dj.draw_samples(case, np.arange(count), seed=seed)
    plain = case.without_study_settings()
    return [
        dj.case_to_dict(
            dj.set_parameters(plain, {p: float(v[i]) for p, v in values.items()})
        )
        for i in range(count)
    ]


def _errors(results, tight) -> dict:
    t = np.array([r["deployment_time"] for r in results])
    tension = np.array([r["min_tension"] for r in results])
    t_ref = np.array([r["deployment_time"] for r in tight])
    tension_ref = np.array([r["min_tension"] for r in tight])
    time_error = np.abs(t - t_ref) / np.abs(t_ref)
    tension_error = np.abs(tension - tension_ref)
    same = [a["status"] == b["status"] for a, b in zip(results, tight, strict=True)]
    return {
        "deployment_time_rel": {
            "median": float(np.median(time_error)),
            "p95": float(np.quantile(time_error, 0.95)),
            "max": float(time_error.max()),
        },
        "min_tension_abs_N": {
            "median": float(np.median(tension_error)),
            "p95": float(np.quantile(tension_error, 0.95)),
            "max": float(tension_error.max()),
        },
        "status_agreement": float(np.mean(same)),
    }


def measure(ctx) -> dict:
    """The classic loop (solve_ivp per sample) at deployjax's accuracy (a quick run:
    three samples, two tolerances)."""
    import classic

    import deployjax as dj
    from deployjax import STATUS_NAMES

    case = dispersed_case()
    n_accuracy = 3 if ctx.quick else 200
    n_timing = 3 if ctx.quick else 300
    repeats = 1 if ctx.quick else 3
    dicts = _sample_dicts(case, max(n_accuracy, n_timing))
    accuracy_dicts = dicts[:n_accuracy]

    # A tight reference: DOP853 at rtol 1e-12 with the reference's own minimum scan.
    start = time.perf_counter()
    tight = [
        classic.reference_simulate(d, rtol=1e-12, atol=1e-12) for d in accuracy_dicts
    ]
    tight_time = time.perf_counter() - start

    # deployjax at its default tolerance, on the same samples (sample i of seed 0).
    mc = dj.monte_carlo(case, 1024, seed=0)
    ours = [
        {
            "status": STATUS_NAMES[int(mc.status[i])],
            "deployment_time": float(mc.deployment_time[i]),
            "min_tension": float(mc.min_tension[i]),
        }
        for i in range(n_accuracy)
    ]
    deployjax_errors = _errors(ours, tight)

    rtols = (1e-5, 3e-6, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8, 3e-9, 1e-9, 3e-10, 1e-10)
    if ctx.quick:
        rtols = (1e-6, 1e-9)
    sweep, chosen = {}, {}
    for method in ("RK45", "DOP853"):
        sweep[method] = {}
        for rtol in rtols:
            results = [
                classic.classic_simulate(d, rtol, rtol, method) for d in accuracy_dicts
            ]
            errors = _errors(results, tight)
            sweep[method][repr(rtol)] = errors
            matched = (
                errors["deployment_time_rel"]["p95"]
                <= deployjax_errors["deployment_time_rel"]["p95"]
                and errors["min_tension_abs_N"]["p95"]
                <= deployjax_errors["min_tension_abs_N"]["p95"]
                and errors["status_agreement"] == 1.0
            )
            if matched and method not in chosen:
                chosen[method] = rtol
        chosen.setdefault(method, rtols[-1])

    timing_dicts = dicts[:n_timing]
    timings = {}
    for method, rtol in chosen.items():
        for key in classic.TIMERS:
            classic.TIMERS[key] = 0.0
        rates, steps = [], 0
        for _ in range(repeats):
            start = time.perf_counter()
            results = [
                classic.classic_simulate(d, rtol, rtol, method) for d in timing_dicts
            ]
            rates.append(n_timing / (time.perf_counter() - start))
            steps = float(np.mean([r["steps"] for r in results]))
        total = sum(classic.TIMERS.values())
        timings[method] = {
            "rtol": rtol,
            "atol": rtol,
            "throughput_per_s": spread(rates),
            "accepted_steps_per_sample": steps,
            "share_in_solve_ivp": classic.TIMERS["solve_ivp"] / total,
            "share_in_min_tension": classic.TIMERS["tension"] / total,
        }
        # The reference as written (T_V scanned on a grid of TENSION_GRID points).
        start = time.perf_counter()
        for d in timing_dicts:
            classic.reference_simulate(d, rtol=rtol, atol=rtol, method=method)
        timings[method]["reference_simulate_per_s"] = n_timing / (
            time.perf_counter() - start
        )
    best = max(timings, key=lambda m: timings[m]["throughput_per_s"]["median"])
    return {
        "samples_accuracy": n_accuracy,
        "samples_timing": n_timing,
        "tight_reference": "reference_simulate of benchmarks/_scipy_reference.py "
        "(tests/reference.py's), DOP853 rtol=atol=1e-12",
        "tight_reference_s_per_sample": tight_time / n_accuracy,
        "deployjax_default_errors": deployjax_errors,
        "deployjax_tolerance": {
            "rtol": float(case.simulation.rtol),
            "atol": float(case.simulation.atol),
        },
        "matching_rule": "loosest rtol (atol = rtol) whose p95 errors in deployment "
        "time and minimum tension are <= deployjax's, with every status equal",
        "sweep_errors": sweep,
        "matched_rtol": chosen,
        "matched_errors": {m: sweep[m][repr(r)] for m, r in chosen.items()},
        "timing": timings,
        "best_method": best,
        "throughput_per_s": timings[best]["throughput_per_s"],
        "reference_tension_grid": classic.reference.TENSION_GRID,
    }


def rows(sections: dict) -> list[dict]:
    """The summary table's rows of the scipy section (with the ratio to
    deployjax's best throughput)."""
    out = Rows()
    add = out.add
    largest = largest_throughput(sections)
    sp = sections.get("scipy", {})
    if sp.get("timing"):
        best = sp["best_method"]
        timing = sp["timing"][best]
        add(
            f"scipy loop ({best}, rtol {timing['rtol']:g}), per sample in Python",
            fmt(timing["throughput_per_s"], unit="/s"),
        )
        for method, t in sp["timing"].items():
            if method != best:
                add(
                    f"  {method} at rtol {t['rtol']:g}",
                    fmt(t["throughput_per_s"], unit="/s"),
                )
        dj_err = sp["deployjax_default_errors"]
        sc_err = sp["matched_errors"][best]
        add(
            "  accuracy p95 vs DOP853 1e-12: deployjax | scipy",
            f"t {dj_err['deployment_time_rel']['p95']:.1e} | {sc_err['deployment_time_rel']['p95']:.1e} rel; "
            f"T_min {dj_err['min_tension_abs_N']['p95']:.1e} | {sc_err['min_tension_abs_N']['p95']:.1e} N",
        )
        if largest:
            ratio = largest[1] / timing["throughput_per_s"]["median"]
            add(
                f"throughput ratio deployjax ({largest[0]}) / scipy",
                f"{ratio:.3g}x",
                f">= {TARGETS['scipy_ratio']:.0f}x",
                ratio,
                TARGETS["scipy_ratio"],
            )
    return out


if __name__ == "__main__":
    from run import main_section

    sys.exit(main_section("scipy"))
