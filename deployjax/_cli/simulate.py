"""``deployjax simulate``: one deployment, its results as text or JSON, the Figure 7 plot."""

from .common import (
    _add_case_arguments,
    _check_outputs,
    _load,
    _write_and_say,
    _write_outputs,
    json_text,
)


def _cmd_simulate(args) -> int:
    _check_outputs({"--plot": args.plot}, inputs=[args.case], plots=["--plot"])
    case = _load(args)
    from .._engine.simulate import simulate

    result = simulate(case)

    def plot(path):
        from .._plot.deployment import plot_deployment

        plot_deployment(result, case, path)

    writers = [("--plot", args.plot, plot)]
    if args.json:
        print(json_text(result.to_json()), flush=True)
        return _write_outputs(args.command, writers)
    print(result.text(case))
    return _write_and_say(args.command, writers)


def _add_simulate(commands) -> None:
    """The ``simulate`` command."""
    simulate = commands.add_parser(
        "simulate",
        help="simulate one deployment up to full stretch, stall or the time limit",
        description=(
            "Integrate eqs. (1)-(2) of TN D-5619 up to full stretch, stall or the time "
            "limit; report the end state and the minimum line tension (eq. 4), and "
            "with elastic lines (a [snatch] table) the line stretch and the snatch "
            "load."
        ),
    )
    _add_case_arguments(simulate)
    simulate.add_argument(
        "--plot",
        metavar="FILE",
        help="write the Figure 7 panels (distance, rate, tension vs time) to FILE",
    )
    simulate.set_defaults(func=_cmd_simulate)
