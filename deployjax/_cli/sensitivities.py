"""``deployjax sensitivities``: derivatives of the results with respect to every parameter."""

import json
import math

from .common import _EXIT_NO_RESULT, _add_case_arguments, _json_number, _load


def _cmd_sensitivities(args) -> int:
    case = _load(args)

    from .._engine.status import STATUS_NAMES
    from .._studies.sensitivity import (
        normalized_sensitivities,
        result_jacobian,
        sensitivity_outputs,
    )

    outputs, jacobian, code = result_jacobian(case)
    status = STATUS_NAMES[code]
    names = sensitivity_outputs(case)
    values = {name: outputs[name] for name in names}
    derivatives = {name: jacobian[name] for name in names}
    # Derivatives of a run that failed or never moved describe nothing.
    reason = None
    if status == "solver_failure":
        reason = "the ODE solver failed, so the run's results have no derivatives"
    elif outputs["deployment_time"] == 0.0:
        reason = "the run ended at t = 0 (the pack never moved): no derivatives"
    undefined = sorted(
        {
            p
            for name, by_path in derivatives.items()
            for p, d in by_path.items()
            if not math.isfinite(d) and math.isfinite(values[name])
        }
    )
    if args.json:
        print(
            json.dumps(
                {
                    "status": status,
                    "values": {k: _json_number(v) for k, v in values.items()},
                    "sensitivities": None
                    if reason
                    else {
                        name: {p: _json_number(d) for p, d in by_path.items()}
                        for name, by_path in derivatives.items()
                    },
                    "reason": reason,
                },
                allow_nan=False,
            )
        )
        return _EXIT_NO_RESULT if reason else 0
    print(f"case: {case.name}   system: {case.deployment.system}   status: {status}")
    print("values: " + ", ".join(f"{k} = {v:.6g}" for k, v in values.items()))
    if reason:
        print(f"no sensitivities: {reason}")
        return _EXIT_NO_RESULT
    if undefined:
        print(
            "undefined (the event's derivative does not exist, e.g. a grazing "
            "full stretch): " + ", ".join(undefined)
        )
    normalized = normalized_sensitivities(case, derivatives, values)
    print("normalized sensitivity (p/f) df/dp, largest first; raw df/dp in brackets")
    paths = sorted(
        derivatives[names[0]],
        key=lambda path: (
            -max(
                abs(normalized[n][path]) if math.isfinite(normalized[n][path]) else 0.0
                for n in names
            )
        ),
    )
    width = max(len(path) for path in paths)
    header = f"{'parameter':<{width}}" + "".join(f"  {n:>26}" for n in names)
    print(header)
    for path in paths:
        cells = "".join(
            f"  {normalized[n][path]:>+10.4f} [{derivatives[n][path]:>+12.4e}]"
            for n in names
        )
        print(f"{path:<{width}}{cells}")
    return 0


def _add_sensitivities(commands) -> None:
    """The ``sensitivities`` command."""
    sens = commands.add_parser(
        "sensitivities",
        help="derivatives of the results with respect to every case parameter",
        description=(
            "d(deployment_time, rate_at_end, min_tension)/d(parameter) (with a "
            "[snatch] table also of line_stretch_time, line_stretch_load and "
            "snatch_load) for every numeric parameter the simulation reads, by "
            "automatic differentiation through the simulation."
        ),
    )
    _add_case_arguments(sens)
    sens.set_defaults(func=_cmd_sensitivities)
