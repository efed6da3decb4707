"""The ``deployjax`` subcommands of the optimize package (registered through the
``deployjax.commands`` entry point)."""

import json
import math
import sys
from pathlib import Path

from ._problem import MAX_DRAWS, MAX_VERIFICATION_SAMPLES


def _probability(text: str) -> float:
    import argparse

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 1), got {value}")
    return value


def _chance(args):
    """The ChanceConstraint of --failure-probability and its options, or None."""
    if args.failure_probability is None:
        return None
    from ._problem import ChanceConstraint

    return ChanceConstraint(
        args.failure_probability,
        draws=args.draws,
        seed=args.seed,
        verification_samples=args.verification_samples,
    )


def _load(args, context):
    """The case (without CASE and with --failure-probability: the built-in dispersed
    default case)."""
    if args.failure_probability is not None:
        return context.load_case(args, builtin="dispersed.toml")
    return context.load_case(args)


def _bar(description: str, unit: str, total: int | None = None):
    """A tqdm progress bar on stderr, off when stderr is not a terminal."""
    from tqdm import tqdm

    return tqdm(
        total=total,
        desc=description,
        unit=unit,
        leave=False,
        disable=None,
        file=sys.stderr,
    )


class _Progress:
    """tqdm progress bars on stderr (off when stderr is not a terminal)."""

    def __init__(self, total: int):
        self.total = total
        self.bars: dict = {}

    def __call__(self, system: str, iteration) -> None:
        if system not in self.bars:
            self.bars[system] = _bar(f"optimizing {system}", "it", self.total)
        bar = self.bars[system]
        bar.update(1)
        bar.set_postfix(
            weight=f"{iteration.objective:.4g} N",
            violation=f"{iteration.violation:.1e}",
            refresh=False,
        )

    def verification(self, system: str, done: int, total: int) -> None:
        """A robust design's verifying Monte-Carlo run: samples done of total (a
        new bar for each run)."""
        key = f"verify {system}"
        bar = self.bars.get(key)
        if bar is None or bar.total != total or done < bar.n:
            if bar is not None:
                bar.close()
            self.bars[key] = _bar(f"verifying {system}", "sample", total)
        bar = self.bars[key]
        bar.update(done - bar.n)

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()


def _finite(value):
    """JSON-safe: non-finite floats become null."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _verdict(design) -> str:
    if design.feasible:
        return "feasible" if design.converged else "feasible, NOT CONVERGED"
    if not design.converged:
        return "no feasible design found yet: NOT CONVERGED"
    return "INFEASIBLE within the bounds"


def _print_design(design) -> None:
    print(
        f"system:    {design.system}   ({_verdict(design)}; "
        f"{design.iterations} iterations)"
    )
    if not design.converged:
        from ._optimizer import TERMINATIONS

        print(
            f"  the optimizer stopped early: {TERMINATIONS[design.termination]}; "
            "this is the best design found so far"
            + (
                " (possibly heavier than the optimum)"
                if design.feasible
                else " (it does not show that the constraints cannot be met)"
            )
            + "; raise --max-iterations"
        )
    for path, value in design.design.items():
        low, high = design.bounds[path]
        bound = "   (at a bound)" if path in design.at_bounds else ""
        print(f"  {path:<32} {value:.8g}   [{low:g}, {high:g}]{bound}")
    print(f"weight:    {design.objective:.6g} N")
    for k, v in design.weight.items():
        if k != "total":
            print(f"  {k:<16} {v:.6g} N")
    print(
        f"plain simulation: {design.status}, deployment time {design.deployment_time:.6g} s, "
        f"min tension {design.min_tension:.6g} N, reaction load {design.reaction_load:.6g} N"
    )
    if design.robust is not None:
        _print_robust(design.robust)
    print("margins (>= 0: met):")
    for name, margin in design.margins.items():
        flag = (
            "   VIOLATED"
            if margin < 0
            else ("   binding" if name in design.active else "")
        )
        print(f"  {name:<16} {margin:+.6g}{flag}")


def _print_robust(robust) -> None:
    check = robust["verification"]
    low, high = check["ci95"]
    print(
        f"failure probability: required <= {robust['failure_probability']:g}; "
        f"smoothed over {robust['draws']} draws (seed {robust['seed']}) "
        f"{robust['surrogate']:.4g} (target {robust['surrogate_target']:.4g}, "
        f"{robust['corrections']} corrections)"
    )
    print(
        f"  verification: {check['samples']} fresh samples (seed {check['seed']}): "
        f"{check['estimate']:.4g} [{low:.4g}, {high:.4g}] (95 %): "
        f"{check['verdict'].upper()}"
    )
    if check["verdict"] != "confirmed":
        print(
            "  the independent Monte Carlo does NOT confirm the requirement "
            "(its 95 % interval is not below P)"
        )


def _cmd_optimize(args, context) -> int:
    context.check_outputs({"--plot": args.plot}, inputs=[args.case], plots=["--plot"])
    case = _load(args, context)
    from ._optimizer import optimize_design

    system = args.system or case.deployment.system
    progress = _Progress(args.max_iterations)
    try:
        design = optimize_design(
            case,
            system=system,
            failure_probability=_chance(args),
            max_iterations=args.max_iterations,
            callback=lambda it: progress(system, it),
            verification_callback=lambda done, total: progress.verification(
                system, done, total
            ),
        )
    except ValueError as error:
        raise context.BadInput(str(error)) from None
    finally:
        progress.close()

    def plot(path):
        from ._plot import plot_convergence

        plot_convergence(design, path)

    writers = [("--plot", args.plot, plot)]
    if args.json:
        print(json.dumps(_finite(design.to_json()), allow_nan=False), flush=True)
        return context.write_outputs(args.command, writers)
    print(f"case:      {case.name}")
    _print_design(design)
    sys.stdout.flush()
    status = context.write_outputs(args.command, writers)
    if args.plot and status == 0:
        print(f"plot:      {args.plot}")
    return status


def _cmd_trade(args, context) -> int:
    if args.failure_probability is not None and args.sweep:
        raise context.BadInput(
            "--sweep: not available with --failure-probability (sweeps are "
            "deterministic trade studies)"
        )
    context.check_outputs(
        {"--report": args.report}, inputs=[args.case], directories=["--report"]
    )
    case = _load(args, context)
    from ._trade import prepare_trade, sweep, trade_study

    progress = _Progress(args.max_iterations)
    try:
        if args.report and args.failure_probability is None:
            # The report's figures simulate every design with its time histories:
            # those programs are traced and compiled with the trade's own.
            prepare_trade(case, designs=True)
        study = trade_study(
            case,
            failure_probability=_chance(args),
            max_iterations=args.max_iterations,
            callback=progress,
            verification_callback=progress.verification,
        )
    except ValueError as error:
        raise context.BadInput(str(error)) from None
    finally:
        progress.close()
    sweeps = []
    for name in args.sweep or []:
        bar = _bar(f"sweep {name}", "point")

        # (not a lambda: mypy cannot infer one with a default argument)
        def tick(i, s, bar=bar) -> None:
            bar.update(1)

        sweeps.append(
            sweep(
                case,
                name,
                max_iterations=args.max_iterations,
                callback=tick,
            )
        )
        bar.close()
    out = study.to_json()
    if sweeps:
        out["sweeps"] = {s.name: s.to_json() for s in sweeps}
    writers = [
        (
            "--report",
            args.report,
            lambda path: _write_report(Path(path), study, sweeps, out),
        )
    ]
    if args.json:
        print(json.dumps(_finite(out), allow_nan=False), flush=True)
        return context.write_outputs(args.command, writers)
    print(f"case: {case.name}\n")
    print(study.table())
    print()
    for reason in study.reasons:
        print(reason)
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
    sys.stdout.flush()
    status = context.write_outputs(args.command, writers)
    if args.report and status == 0:
        print(f"\nreport: {args.report}/trade.md, trade.json and figures")
    return status


def _write_report(directory: Path, study, sweeps, out) -> None:
    from ._plot import plot_convergence, plot_designs, plot_sweep, plot_weights

    directory.mkdir(parents=True, exist_ok=True)
    (directory / "trade.json").write_text(
        json.dumps(_finite(out), indent=2, allow_nan=False) + "\n"
    )
    markdown = study.markdown()
    for s in sweeps:
        markdown += f"\n## Sweep: {s.name}\n\n![{s.name}](sweep_{s.name}.png)\n"
    markdown += "\n![designs](designs.png)\n\n![weights](weights.png)\n"
    (directory / "trade.md").write_text(markdown)
    plot_designs(study, directory / "designs.png")
    plot_weights(study, directory / "weights.png")
    for system, design in study.designs.items():
        plot_convergence(design, directory / f"convergence_{system}.png")
    for s in sweeps:
        plot_sweep(s, directory / f"sweep_{s.name}.png")
    import matplotlib.pyplot as plt

    plt.close("all")


_BOUNDS_SOURCES = {
    "system": "the system's built-in bounds",
    "case": "the case's [[optimize.variables]] entry",
    "given": "given by --low and --high",
    "derived": "derived: a decade either side of the case's value",
}


_MINIMUM_OPTIONS = {
    "variable.parameter": "--variable",
    "variable.low": "--low",
    "variable.high": "--high",
    "bounds": "--low/--high",
}


def _bounds_source(source: str) -> str:
    if source.endswith("+given"):
        return f"one bound given, the other {_BOUNDS_SOURCES[source[:-6]]}"
    return _BOUNDS_SOURCES[source]


def _cmd_minimum(args, context) -> int:
    case = context.load_case(args)
    from deployjax import CaseError

    from ._minimum import minimum_design

    system = args.system or case.deployment.system
    bounds = (args.low, args.high)
    try:
        design = minimum_design(
            case, system=system, variable=args.variable, bounds=bounds, grid=args.grid
        )
    except CaseError as error:  # named by the options that set it
        option = _MINIMUM_OPTIONS.get(error.path, error.path)
        raise context.BadInput(f"{option}: {error.problem}") from None
    if args.json:
        print(json.dumps(design.to_json(), allow_nan=False))
        return 0
    print(f"case:     {case.name}")
    print(f"system:   {design.system}   variable: {design.variable}")
    print(
        f"bounds:   {design.bounds[0]:.6g} .. {design.bounds[1]:.6g}   "
        f"({_bounds_source(design.bounds_source)})"
    )
    if design.value is None:
        print("no value within the bounds meets any combination of the constraints")
        return 0
    print(f"minimum:  {design.value:.8g}   (binding constraint: {design.binding})")
    print("margins at the minimum (>= 0: met):")
    for name, margin in design.margins.items():
        flag = "" if margin >= 0 else "   VIOLATED"
        print(f"  {name:<16} {margin:+.6g}{flag}")
    if not design.feasible:
        print(
            "infeasible within the bounds: "
            + ", ".join(design.violated)
            + " cannot be met together with the others"
        )
    if design.sensitivities:
        print("largest sensitivities d minimum / d parameter:")
        ranked = sorted(design.sensitivities.items(), key=lambda kv: -abs(kv[1]))
        for path, value in ranked[:10]:
            print(f"  {path:<44} {value:+.6g}")
    return 0


def _add_max_iterations(parser, context) -> None:
    parser.add_argument(
        "--max-iterations",
        type=context.integer_option(1, 10**6),
        default=400,
        help="most optimizer iterations per system (default 400)",
    )


def _add_robust(parser, context) -> None:
    group = parser.add_argument_group(
        "robust design",
        "with --failure-probability the constraints are the failure probability "
        "under the case's [[dispersions]] (without CASE: the built-in dispersed "
        "default case) and the nominal reaction load",
    )
    group.add_argument(
        "--failure-probability",
        type=_probability,
        metavar="P",
        help="the largest allowed probability of slack lines, stall or lateness",
    )
    group.add_argument(
        "--draws",
        type=context.integer_option(1, MAX_DRAWS),
        metavar="N",
        help=f"fixed draws of the smoothed surrogate, at most {MAX_DRAWS} "
        "(default max(512, 10/P))",
    )
    group.add_argument(
        "--seed",
        type=context.integer_option(0, context.max_seed),
        default=0,
        help="seed of the draws, 0 to 2^63 - 1 (default 0)",
    )
    group.add_argument(
        "--verification-samples",
        type=context.integer_option(1, MAX_VERIFICATION_SAMPLES),
        metavar="M",
        help="samples of the independent verification (default about 200/P)",
    )


def _add_optimize(commands, context) -> None:
    """The ``optimize`` command."""
    optimize = commands.add_parser(
        "optimize",
        help="the lightest design of one system that meets every constraint",
        description=(
            "Gradient-based design (optax, augmented Lagrangian, gradients by forward "
            "mode through the diffrax simulation) of one deployment system: minimize "
            "hardware weight plus reaction-load structure "
            "(optimize.structure_weight_per_reaction_load) over the system's design "
            "variables (mortar ejection velocity; drogue drag area; rocket total "
            "impulse and thrust; plus the case's [[optimize.variables]]) subject to "
            "the case's [constraints]. The result is checked with the plain "
            "simulation: a design reported feasible meets every constraint."
        ),
    )
    context.add_case_arguments(optimize)
    optimize.add_argument(
        "--plot", metavar="FILE", help="write a convergence plot (PNG, PDF, SVG)"
    )
    _add_max_iterations(optimize, context)
    _add_robust(optimize, context)
    optimize.set_defaults(func=lambda args: _cmd_optimize(args, context))


def _add_trade(commands, context) -> None:
    """The ``trade`` command."""
    from ._trade import SWEEPS

    trade = commands.add_parser(
        "trade",
        help="optimize every system and recommend one (the report's SELECTION)",
        description=(
            "Trade study: every system the case has a table for is optimized as by "
            "`deployjax optimize`; prints a table of design, weight breakdown, "
            "reaction load, deployment time, minimum tension and margins, and "
            "recommends the lightest feasible system with the reasons."
        ),
    )
    context.add_case_arguments(trade)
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
    _add_max_iterations(trade, context)
    _add_robust(trade, context)
    trade.set_defaults(func=lambda args: _cmd_trade(args, context))


def _add_minimum(commands, context) -> None:
    """The ``minimum`` command."""
    minimum = commands.add_parser(
        "minimum",
        help="the smallest value of a design variable that meets every constraint",
        description=(
            "Exact minimum design: the smallest value of one design variable (by "
            "default the mortar ejection velocity, the drogue drag area or the rocket "
            "total impulse) for which the suspension lines stay in tension until full "
            "stretch, full stretch is reached within max_deployment_time, and the "
            "reaction load stays below max_reaction_load (the case's [constraints]); "
            "found by root finding on the binding constraint, with its sensitivities "
            "by the implicit function theorem."
        ),
    )
    context.add_case_arguments(minimum)
    minimum.add_argument(
        "--variable",
        metavar="PATH",
        help="design variable's parameter path (default: the system's main one)",
    )
    minimum.add_argument(
        "--low",
        type=float,
        help=(
            "lower bound of the search (default: the case's [[optimize.variables]] "
            "entry, the system's built-in bounds, or a tenth of the case's value)"
        ),
    )
    minimum.add_argument(
        "--high",
        type=float,
        help="upper bound of the search (default: likewise, or 10 times the value)",
    )
    minimum.add_argument(
        "--grid",
        type=context.integer_option(4, 10000),
        default=24,
        help="grid points bracketing the answer, 4 to 10000 (default 24)",
    )
    minimum.set_defaults(func=lambda args: _cmd_minimum(args, context))


def register(commands, context) -> None:
    """Add ``minimum``, ``optimize`` and ``trade`` to the ``deployjax`` command line."""
    for add in (_add_optimize, _add_trade, _add_minimum):
        add(commands, context)
