"""The classic approach: one deployment at a time with scipy's ``solve_ivp``.

The model is the independent reference of ``tests/reference.py``, in the
benchmarks' own copy ``_scipy_reference.py`` (its right-hand side ``_rhs`` and
tension ``_tension``; it does not import deployjax). The loop is
written the way such codes usually are: per sample, one ``solve_ivp`` call per
segment (a section, or the rocket's burn), restarted at the terminal events
"x reaches the section's end" and "the rate falls to zero" and at burnout, and the
minimum line tension taken over the accepted steps and refined by Brent's method on
the dense output next to the smallest one. This computes what deployjax computes
(status, deployment time, rate at the end, minimum of T_V over the run); the
reference's own ``reference_simulate`` also scans T_V on a grid of
``TENSION_GRID`` points per segment, which a production loop would not do (it is
timed separately to show its share).

Run alone, ``python benchmarks/classic.py [--quick] [-n N]`` times both on the
default case (``deployjax/cases/default.toml``, read as TOML: no deployjax) and
prints a JSON line of their figures; the scipy section of ``run.py`` is the
benchmark proper.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import tomllib
from pathlib import Path

import _scipy_reference as reference
import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

reference_simulate = reference.reference_simulate

DEFAULT_CASE = (
    Path(__file__).resolve().parents[1] / "deployjax" / "cases" / "default.toml"
)

#: Accumulated wall time inside ``solve_ivp`` (s), for the profile of the loop.
TIMERS = {"solve_ivp": 0.0, "tension": 0.0}


def classic_simulate(case: dict, rtol: float, atol: float, method: str = "RK45"):
    """One deployment of the case-file dict ``case`` (its ``deployment.system``).

    Returns ``{"status", "deployment_time", "rate_at_end", "min_tension",
    "min_tension_time", "steps"}``; ``steps`` counts the accepted steps of all
    segments.
    """
    m = reference._build(case, None, None, None)
    n = m.n_sections
    t = 0.0
    y = np.array([0.0, m.rate0, m.v0, m.h0])
    k = 0
    burning = m.system == "rocket" and m.burn_time > 0.0
    best_tension, best_time = float(reference._tension(m, 0, 0.0, y)), 0.0
    steps = 0
    if y[1] <= 0.0 and reference._rhs(m, k, burning, t, y)[1] <= 0.0:
        return {
            "status": "stall",
            "deployment_time": 0.0,
            "rate_at_end": float(y[1]),
            "min_tension": best_tension,
            "min_tension_time": 0.0,
            "steps": 0,
        }
    status = None
    while status is None:
        t_stop = min(m.burn_time, m.time_limit) if burning else m.time_limit
        edge = float(m.boundaries[k + 1])

        def boundary(t_, y_, edge=edge):
            return y_[0] - edge

        boundary.terminal = True
        boundary.direction = 1.0

        def stall(t_, y_):
            return y_[1]

        stall.terminal = True
        stall.direction = -1.0

        start = time.perf_counter()
        sol = solve_ivp(
            lambda t_, y_, k=k, b=burning: reference._rhs(m, k, b, t_, y_),
            (t, t_stop),
            y,
            method=method,
            rtol=rtol,
            atol=atol,
            events=(boundary, stall),
            dense_output=True,
        )
        middle = time.perf_counter()
        if sol.status < 0:
            raise RuntimeError(f"solve_ivp failed: {sol.message}")
        steps += len(sol.t) - 1
        # Minimum of T_V: the accepted steps, then Brent's method on the dense
        # output around the smallest one when it is interior.
        tension = reference._tension(m, k, sol.t, sol.y)
        i = int(np.argmin(tension))
        if tension[i] < best_tension:
            best_tension, best_time = float(tension[i]), float(sol.t[i])
        if 0 < i < len(tension) - 1:
            found = minimize_scalar(
                lambda s, k=k, sol=sol: float(reference._tension(m, k, s, sol.sol(s))),
                bounds=(sol.t[i - 1], sol.t[i + 1]),
                method="bounded",
                options={"xatol": 1e-12 * max(1.0, float(sol.t[-1]))},
            )
            if found.fun < best_tension:
                best_tension, best_time = float(found.fun), float(found.x)
        TIMERS["solve_ivp"] += middle - start
        TIMERS["tension"] += time.perf_counter() - middle

        t, y = float(sol.t[-1]), sol.y[:, -1].copy()
        if sol.status == 1 and len(sol.t_events[0]):
            y[0] = edge
            if k == n - 1:
                status = "full_stretch"
            else:
                k += 1
        elif sol.status == 1:
            status = "stall"
        elif burning and t_stop == m.burn_time and m.burn_time < m.time_limit:
            burning = False
        else:
            status = "time_limit"
    return {
        "status": status,
        "deployment_time": t,
        "rate_at_end": float(y[1]),
        "min_tension": best_tension,
        "min_tension_time": best_time,
        "steps": steps,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one run of each")
    parser.add_argument("-n", type=int, default=None, help="runs of each (20)")
    parser.add_argument("--rtol", type=float, default=1e-8, help="classic loop's")
    args = parser.parse_args(argv)
    runs = args.n or (1 if args.quick else 20)
    case = tomllib.loads(DEFAULT_CASE.read_text())
    out = {"case": "default", "runs": runs, "rtol": args.rtol}
    for name, run in (
        ("classic_simulate", lambda: classic_simulate(case, args.rtol, args.rtol)),
        ("reference_simulate", lambda: reference_simulate(case)),
    ):
        times = []
        for _ in range(runs):
            start = time.perf_counter()
            result = run()
            times.append(time.perf_counter() - start)
        out[name] = {
            "status": result["status"],
            "deployment_time": result["deployment_time"],
            "min_tension": result["min_tension"],
            "median_s": float(np.median(times)),
        }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
