"""The design variables of each system's design problem."""

from deployjax import SYSTEMS, Case, DesignVariable

#: Each system's own design variables, (path, low, high), the first being the one an
#: exact minimum design solves for: what each extraction system class declares
#: (``design_variables``; rocket thrust, which only moves the constraints, is the
#: rocket's second). Override any bounds with an ``[[optimize.variables]]`` entry of
#: the same path.
SYSTEM_VARIABLES: dict[str, tuple[tuple[str, float, float], ...]] = {
    kind: cls.design_variables for kind, cls in SYSTEMS.items()
}


def _table(path: str) -> str:
    return path.split(".")[0].split("[")[0]


def design_variables(
    case: Case, system: str | None = None
) -> tuple[DesignVariable, ...]:
    """The design variables of ``system``'s problem (default
    ``case.deployment.system``).

    The system's own ([`SYSTEM_VARIABLES`][optimize.SYSTEM_VARIABLES]), then the case's
    ``[[optimize.variables]]``. A case variable with the path of a system variable
    replaces its bounds; one in another system's table (e.g. ``rocket.thrust`` while
    designing the mortar) is left out.
    """
    system = system or case.deployment.system
    extra = {v.parameter: v for v in case.optimize.variables}
    # (mypy reads dict.pop's default as the type of `or`'s right operand, and types
    # DesignVariable's bounds as arrays although its converter takes floats.)
    variables = [
        extra.pop(path, None) or DesignVariable(path, low, high)  # type: ignore[arg-type, truthy-bool]
        for path, low, high in SYSTEM_VARIABLES[system]
    ]
    others = set(SYSTEMS) - {system}
    variables += [v for v in extra.values() if _table(v.parameter) not in others]
    return tuple(variables)
