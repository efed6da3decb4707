"""``deployjax optimize``: the lightest design of one system."""

import sys

from ._common import (
    add_max_iterations,
    add_robust,
    chance,
    load,
    optimizing,
    print_json,
)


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
        from .._optimizer import TERMINATIONS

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
    case = load(args, context)
    from .._optimizer import optimize_design

    system = args.system or case.deployment.system
    with optimizing(args, context) as progress:
        design = optimize_design(
            case,
            system=system,
            failure_probability=chance(args),
            max_iterations=args.max_iterations,
            callback=lambda it: progress(system, it),
            verification_callback=lambda done, total: progress.verification(
                system, done, total
            ),
        )

    def plot(path):
        from .._plot import plot_convergence

        plot_convergence(design, path)

    writers = [("--plot", args.plot, plot)]
    if args.json:
        return print_json(design.to_json(), args, context, writers)
    print(f"case:      {case.name}")
    _print_design(design)
    sys.stdout.flush()
    status = context.write_outputs(args.command, writers)
    if args.plot and status == 0:
        print(f"plot:      {args.plot}")
    return status


def add_optimize(commands, context) -> None:
    """The ``optimize`` command."""
    optimize = commands.add_parser(
        "optimize",
        help="the lightest design of one system that meets every constraint",
        description=(
            "Gradient-based design (SQP with exact gradients by forward "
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
    add_max_iterations(optimize, context)
    add_robust(optimize, context)
    optimize.set_defaults(func=lambda args: _cmd_optimize(args, context))
