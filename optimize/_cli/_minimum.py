"""``deployjax minimum``: the smallest value of a design variable that meets every
constraint."""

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

    from .._minimum import minimum_design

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
        print(context.json_text(design.to_json()))
    else:
        _print_minimum(case, design)
    return 0


def _print_minimum(case, design) -> None:
    print(f"case:     {case.name}")
    print(f"system:   {design.system}   variable: {design.variable}")
    print(
        f"bounds:   {design.bounds[0]:.6g} .. {design.bounds[1]:.6g}   "
        f"({_bounds_source(design.bounds_source)})"
    )
    if design.value is None:
        print("no value within the bounds meets any combination of the constraints")
        return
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


def add_minimum(commands, context) -> None:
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
