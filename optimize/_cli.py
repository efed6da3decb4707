"""The ``deployjax`` subcommands of the optimize package (registered through the
``deployjax.commands`` entry point)."""

import json


def _cmd_minimum(args, context) -> int:
    case = context.load_case(args)
    from ._minimum import DESIGN_VARIABLES, minimum_design

    system = args.system or case.deployment.system
    bounds = None
    if args.low is not None or args.high is not None:
        default = DESIGN_VARIABLES[system][1]
        bounds = (
            default[0] if args.low is None else args.low,
            default[1] if args.high is None else args.high,
        )
    try:
        design = minimum_design(
            case, system=system, variable=args.variable, bounds=bounds, grid=args.grid
        )
    except (ValueError, KeyError) as error:
        raise context.BadInput(str(error).strip("'\"")) from None
    if args.json:
        print(json.dumps(design.to_json(), allow_nan=False))
        return 0
    print(f"case:     {case.name}")
    print(f"system:   {design.system}   variable: {design.variable}")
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


def register(commands, context) -> None:
    """Add ``minimum`` to the ``deployjax`` command line."""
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
    minimum.add_argument("--low", type=float, help="lower bound of the search")
    minimum.add_argument("--high", type=float, help="upper bound of the search")
    minimum.add_argument(
        "--grid", type=int, default=24, help="grid points bracketing the answer"
    )
    minimum.set_defaults(func=lambda args: _cmd_minimum(args, context))
