"""``deployjax sensitivities``: derivatives of the results with respect to every parameter."""

from .common import _EXIT_NO_RESULT, _add_case_arguments, _load, json_text


def _cmd_sensitivities(args) -> int:
    case = _load(args)
    from .._studies.sensitivity import sensitivity_report

    report = sensitivity_report(case)
    if args.json:
        print(json_text(report.to_json()))
    else:
        print(report.text())
    return _EXIT_NO_RESULT if report.reason else 0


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
