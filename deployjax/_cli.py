"""The ``deployjax`` command line."""

import argparse
import json
import sys
from pathlib import Path

from ._systems import SYSTEMS

_EXIT_BAD_INPUT = 2


class _BadInput(Exception):
    """A user error: printed as one line, exit status 2."""


def _load(args):
    from ._casefile import CaseError, default_case, load_case

    try:
        if args.case is None:
            return default_case(system=args.system)
        return load_case(args.case, system=args.system)
    except CaseError as error:
        raise _BadInput(str(error)) from None


def _check_writable(path: str | None, option: str) -> None:
    if path is None:
        return
    parent = Path(path).resolve().parent
    if not parent.is_dir():
        raise _BadInput(f"{option}: directory {str(parent)!r} does not exist")


def _result_json(result) -> dict:
    from ._status import status_name

    history = result.history()
    return {
        "status": status_name(result.status),
        "deployment_time": float(result.deployment_time),
        "deployed_length": float(result.deployed_length),
        "rate_at_end": float(result.rate_at_end),
        "vehicle_velocity_at_end": float(result.vehicle_velocity_at_end),
        "min_tension": float(result.min_tension),
        "min_tension_time": float(result.min_tension_time),
        "series": {
            "t": history["t"].tolist(),
            "x": history["x"].tolist(),
            "rate": history["rate"].tolist(),
            "vehicle_velocity": history["vehicle_velocity"].tolist(),
            "tension": history["tension"].tolist(),
        },
    }


def _cmd_simulate(args) -> int:
    _check_writable(args.plot, "--plot")
    case = _load(args)
    from ._simulate import simulate

    result = simulate(case)
    out = _result_json(result)
    if args.plot:
        from ._plot import plot_deployment

        plot_deployment(result, case, args.plot)
    if args.json:
        print(json.dumps(out, allow_nan=False))
        return 0
    print(f"case:                 {case.name}")
    print(f"system:               {case.deployment.system}")
    print(f"status:               {out['status']}")
    print(f"deployment time:      {out['deployment_time']:.6f} s")
    print(f"deployed length:      {out['deployed_length']:.4f} m")
    print(f"rate at end:          {out['rate_at_end']:.4f} m/s")
    print(f"vehicle speed at end: {out['vehicle_velocity_at_end']:.3f} m/s")
    print(
        f"minimum line tension: {out['min_tension']:.3f} N at t = "
        f"{out['min_tension_time']:.6f} s"
    )
    required = float(case.constraints.min_tension)
    if out["min_tension"] < required:
        print(f"  lines go slack: minimum tension is below {required:g} N")
    if args.plot:
        print(f"plot written to {args.plot}")
    return 0


def _cmd_sensitivities(args) -> int:
    case = _load(args)
    from ._paths import get_parameter
    from ._sensitivity import SENSITIVITY_OUTPUTS, sensitivities
    from ._simulate import simulate

    derivatives = sensitivities(case)
    if args.json:
        print(json.dumps(derivatives, allow_nan=False))
        return 0
    result = simulate(case, save_series=False)
    values = {name: float(getattr(result, name)) for name in SENSITIVITY_OUTPUTS}
    print(f"case: {case.name}   system: {case.deployment.system}")
    print("values: " + ", ".join(f"{k} = {v:.6g}" for k, v in values.items()))
    print("normalized sensitivity (p/f) df/dp, largest first; raw df/dp in brackets")
    rows = []
    for path in derivatives[SENSITIVITY_OUTPUTS[0]]:
        p = float(get_parameter(case, path))
        normalized = [
            p * derivatives[name][path] / values[name] if values[name] else 0.0
            for name in SENSITIVITY_OUTPUTS
        ]
        rows.append((max(abs(v) for v in normalized), path, normalized))
    rows.sort(key=lambda r: -r[0])
    width = max(len(r[1]) for r in rows)
    header = f"{'parameter':<{width}}" + "".join(
        f"  {n:>26}" for n in SENSITIVITY_OUTPUTS
    )
    print(header)
    for _, path, normalized in rows:
        cells = "".join(
            f"  {v:>+10.4f} [{derivatives[n][path]:>+12.4e}]"
            for v, n in zip(normalized, SENSITIVITY_OUTPUTS, strict=True)
        )
        print(f"{path:<{width}}{cells}")
    return 0


def _parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="deployjax",
        description=(
            "Differentiable analysis of parachute deployment by mortar, drogue or "
            "rocket (NASA TN D-5619)."
        ),
    )
    parser.add_argument(
        "--version", action="version", version=f"deployjax {__version__}"
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    def add_case_arguments(sub):
        sub.add_argument(
            "case",
            nargs="?",
            metavar="CASE",
            help="TOML case file (default: the built-in default case)",
        )
        sub.add_argument(
            "--system",
            choices=sorted(SYSTEMS),
            help="run this extraction system instead of the case's deployment.system",
        )
        sub.add_argument("--json", action="store_true", help="print JSON on stdout")

    simulate = commands.add_parser(
        "simulate",
        help="simulate one deployment up to full stretch, stall or the time limit",
        description=(
            "Integrate eqs. (1)-(2) of TN D-5619 up to full stretch, stall or the time "
            "limit; report the end state and the minimum line tension (eq. 4)."
        ),
    )
    add_case_arguments(simulate)
    simulate.add_argument(
        "--plot",
        metavar="FILE",
        help="write the Figure 7 panels (distance, rate, tension vs time) to FILE",
    )
    simulate.set_defaults(func=_cmd_simulate)

    sens = commands.add_parser(
        "sensitivities",
        help="derivatives of the results with respect to every case parameter",
        description=(
            "d(deployment_time, rate_at_end, min_tension)/d(parameter) for every "
            "numeric parameter the simulation reads, by automatic differentiation "
            "through the simulation."
        ),
    )
    add_case_arguments(sens)
    sens.set_defaults(func=_cmd_sensitivities)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``deployjax`` console script."""
    parser = _parser()
    args = parser.parse_args(argv)
    from ._cache import enable_compilation_cache

    enable_compilation_cache()
    try:
        return args.func(args)
    except _BadInput as error:
        print(f"deployjax {args.command}: error: {error}", file=sys.stderr)
        return _EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
