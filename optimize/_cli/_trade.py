"""``deployjax trade``: every system optimized, one recommended, and sweeps."""

import sys
from pathlib import Path

from ._common import (
    add_max_iterations,
    add_robust,
    bar,
    chance,
    load,
    optimizing,
    print_json,
)


def _sweeps(args, case) -> list:
    """The sweeps of --sweep (each with its progress bar)."""
    from .._trade import sweep

    sweeps = []
    for name in args.sweep or []:
        progress = bar(f"sweep {name}", "point")

        # (not a lambda: mypy cannot infer one with a default argument)
        def tick(i, s, progress=progress) -> None:
            progress.update(1)

        sweeps.append(
            sweep(case, name, max_iterations=args.max_iterations, callback=tick)
        )
        progress.close()
    return sweeps


def _print_trade(case, study, sweeps) -> None:
    print(f"case: {case.name}\n")
    print(study.table())
    print()
    from .._table import wrapped

    for reason in study.reasons:
        print(wrapped(reason))
    for s in sweeps:
        print(f"\nsweep {s.name}: optimized weight (N) against {s.label}")
        systems = list(s.weights)
        print(
            f"{'value':>12}  "
            + "  ".join(f"{x:>10}" for x in systems)
            + "  recommended"
        )
        for i, value in enumerate(s.values):
            cells = [
                f"{s.weights[x][i]:>10.4g}"
                if s.feasible[x][i]
                else f"{'infeasible':>10}"
                for x in systems
            ]
            print(
                f"{value:>12.4g}  " + "  ".join(cells) + f"  {s.recommended[i] or '-'}"
            )


def _cmd_trade(args, context) -> int:
    if args.failure_probability is not None and args.sweep:
        raise context.BadInput(
            "--sweep: not available with --failure-probability (sweeps are "
            "deterministic trade studies)"
        )
    context.check_outputs(
        {"--report": args.report}, inputs=[args.case], directories=["--report"]
    )
    case = load(args, context)
    from .._trade import prepare_trade, trade_study

    for system in args.systems or ():
        if getattr(case, system) is None:
            raise context.BadInput(f"--systems: the case has no [{system}] table")

    with optimizing(args, context) as progress:
        if args.report and args.failure_probability is None:
            # The report's figures simulate every design with its time histories:
            # those programs are traced and compiled with the trade's own.
            prepare_trade(case, args.systems, designs=True)
        study = trade_study(
            case,
            systems=args.systems,
            failure_probability=chance(args),
            max_iterations=args.max_iterations,
            callback=progress,
            verification_callback=progress.verification,
        )
    sweeps = _sweeps(args, case)
    out = study.to_json()
    if sweeps:
        out["sweeps"] = {s.name: s.to_json() for s in sweeps}

    def report(path) -> None:
        context.say(f"writing the report's figures into {path} ...")
        _write_report(
            Path(path), study, sweeps, context.json_text(out, indent=2, warn=False)
        )

    writers = [("--report", args.report, report)]
    if args.json:
        return print_json(out, args, context, writers)
    _print_trade(case, study, sweeps)
    sys.stdout.flush()
    status = context.write_outputs(args.command, writers)
    if args.report and status == 0:
        print(f"\nreport: {args.report}/trade.md, trade.json and figures")
    return status


def _write_report(directory: Path, study, sweeps, trade_json: str) -> None:
    from .._plot import plot_convergence, plot_designs, plot_sweep, plot_weights

    directory.mkdir(parents=True, exist_ok=True)
    (directory / "trade.json").write_text(trade_json + "\n")
    markdown = study.markdown()
    for s in sweeps:
        markdown += f"\n## Sweep: {s.name}\n\n![{s.name}](sweep_{s.name}.png)\n"
    markdown += "\n![designs](designs.png)\n\n![weights](weights.png)\n"
    markdown += "\n## Convergence\n\n" + "".join(
        f"![{system}](convergence_{system}.png)\n\n" for system in study.designs
    )
    (directory / "trade.md").write_text(markdown)
    plot_designs(study, directory / "designs.png")
    plot_weights(study, directory / "weights.png")
    for system, design in study.designs.items():
        plot_convergence(design, directory / f"convergence_{system}.png")
    for s in sweeps:
        plot_sweep(s, directory / f"sweep_{s.name}.png")
    import matplotlib.pyplot as plt

    plt.close("all")


def add_trade(commands, context) -> None:
    """The ``trade`` command."""
    from .._sweeps import SWEEPS

    trade = commands.add_parser(
        "trade",
        help="optimize every system and recommend one (the report's SELECTION)",
        # No prefixes: "--system drogue" is refused, not taken for --systems.
        allow_abbrev=False,
        description=(
            "Trade study: every system the case has a table for (or those of "
            "--systems) is optimized as by `deployjax optimize`; prints a table of "
            "design, weight breakdown, reaction load, deployment time, minimum "
            "tension, opening load and margins, and recommends the lightest "
            "feasible system with the reasons."
        ),
    )
    context.add_case_arguments(trade, system=False)
    trade.add_argument(
        "--systems",
        metavar="LIST",
        type=context.system_list,
        help="only these systems, comma-separated (e.g. mortar,rocket; default: "
        "every system the case has a table for)",
    )
    trade.add_argument(
        "--report",
        metavar="DIR",
        help="write trade.md, trade.json and figures into DIR",
    )
    trade.add_argument(
        "--sweep",
        action="append",
        choices=list(SWEEPS),
        help="also sweep a parameter (repeatable)",
    )
    add_max_iterations(trade, context)
    add_robust(trade, context)
    trade.set_defaults(func=lambda args: _cmd_trade(args, context))
