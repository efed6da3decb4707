"""The peer: the default case's minimum mortar ejection velocity in AeroSandbox.

The same question ``deployjax minimum --system mortar`` answers, written by hand as
a trajectory optimization in AeroSandbox (CasADi + IPOPT) the way a designer would
without deployjax: one phase per parachute section (m', F_fr and K jump at a
section's end), the states collocated by AeroSandbox's cubic method on a fixed grid
of nodes per phase, the line tension T_V >= 0 imposed at the nodes only, x reaching
each section's end at the end of its phase, and the ejection velocity minimized.
The physics is eqs. (1), (2), (4) and (8) of TN D-5619 for a mortar (no extractor
force or mass), a constant atmosphere and level flight, with the default case's
numbers read from ``deployjax/cases/default.toml`` (so the two tools answer the
same question); nothing else of deployjax is used.

Run ``python benchmarks/peer_aerosandbox.py [--nodes N] [--repeat R] [--quick]``:
prints a JSON line with the answer, the time of the first solve (model building
included) and of each re-solve in the same process (``--quick``: 12 nodes, one
re-solve). Needs ``pip install aerosandbox`` (the ``benchmarks`` extra of
deployjax's pyproject), not a runtime dependency: without it the line says so
(``{"skipped": ...}``), and the exit status is 1, 0 in a quick run.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import tomllib
from pathlib import Path

DEFAULT_CASE = (
    Path(__file__).resolve().parents[1] / "deployjax" / "cases" / "default.toml"
)


def minimum_ejection_velocity(case: dict, nodes: int) -> float:
    """Solve the collocation problem; returns the minimum ejection velocity (m/s)."""
    import aerosandbox as asb
    import aerosandbox.numpy as anp

    atmosphere, vehicle, bag = case["atmosphere"], case["vehicle"], case["bag"]
    assert (
        atmosphere["model"] == "constant" and case["flight"]["flight_path_angle"] == 0
    )
    density, pressure = atmosphere["density"], atmosphere["pressure"]
    sections = case["parachute"]["sections"]
    total_mass = sum(s["mass"] for s in sections)

    opti = asb.Opti()
    ejection_velocity = opti.variable(init_guess=40.0, lower_bound=1.0)
    start, mass_before = 0.0, 0.0
    previous = None
    for section in sections:
        length, end = section["length"], start + section["length"]
        linear_density = section["mass"] / length
        duration = opti.variable(init_guess=length / 30.0, lower_bound=1e-3)
        t = anp.linspace(0.0, duration, nodes)
        x = opti.variable(init_guess=anp.linspace(start, end, nodes))
        rate = opti.variable(init_guess=30.0, n_vars=nodes, lower_bound=0.0)
        speed = opti.variable(init_guess=case["flight"]["velocity"], n_vars=nodes)

        unfurled = mass_before + linear_density * (x - start)  # m_u
        exit_mass = total_mass - unfurled + bag["mass"]  # m_e, eq. (A5)
        carried = vehicle["mass"] + unfurled
        q = 0.5 * density * speed**2
        k_rate = section["pressure_parameter"] * rate
        resistance = section["friction"] + pressure * bag["area"] * k_rate / (
            1.0 + k_rate
        )  # eq. (8)
        pickup = linear_density * rate**2
        drag = vehicle["drag_area"] * q
        pull = bag["wake_factor"] * bag["drag_area"] * q
        deployment_acceleration = pull / exit_mass - (
            drag / carried
            + pickup / carried
            + (1 / carried + 1 / exit_mass) * resistance
        )  # eq. (1)
        vehicle_acceleration = -(drag + pickup + resistance) / carried  # eq. (2)
        tension = pickup + resistance + unfurled * vehicle_acceleration  # eq. (4)

        for derivative, variable in (
            (rate, x),
            (deployment_acceleration, rate),
            (vehicle_acceleration, speed),
        ):
            opti.constrain_derivative(
                derivative=derivative,
                variable=variable,
                with_respect_to=t,
                method="cubic",
            )
        opti.subject_to([x[0] == start, x[-1] == end, tension >= 0])
        if previous is None:
            opti.subject_to(
                [rate[0] == ejection_velocity, speed[0] == case["flight"]["velocity"]]
            )
        else:
            opti.subject_to([rate[0] == previous[0][-1], speed[0] == previous[1][-1]])
        previous = (rate, speed)
        start, mass_before = end, mass_before + section["mass"]
    opti.minimize(ejection_velocity)
    solution = opti.solve(verbose=False)
    return float(solution(ejection_velocity))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nodes", type=int, help="nodes per phase (120)")
    parser.add_argument("--repeat", type=int, default=3, help="re-solves")
    parser.add_argument("--quick", action="store_true", help="12 nodes, 1 re-solve")
    args = parser.parse_args(argv)
    nodes = args.nodes or (12 if args.quick else 120)
    repeat = min(args.repeat, 1) if args.quick else args.repeat
    try:
        import aerosandbox  # noqa: F401
    except ImportError:
        print(
            "aerosandbox is not installed (pip install aerosandbox): skipped",
            file=sys.stderr,
        )
        print(json.dumps({"skipped": "aerosandbox is not installed"}))
        return 0 if args.quick else 1
    start = time.perf_counter()
    case = tomllib.loads(DEFAULT_CASE.read_text())
    value = minimum_ejection_velocity(case, nodes)
    first = time.perf_counter() - start
    again = []
    for _ in range(repeat):
        start = time.perf_counter()
        minimum_ejection_velocity(case, nodes)
        again.append(time.perf_counter() - start)
    print(
        json.dumps(
            {"value": value, "nodes": nodes, "first_s": first, "resolve_s": again}
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
