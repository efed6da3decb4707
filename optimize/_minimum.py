"""Exact minimum designs: the smallest value of one design variable that meets every
constraint, found by root finding on the binding constraint, with its sensitivities
by the implicit function theorem.

This is the report's own procedure for a forced-ejection system ("the integration is
performed for a range of ejection velocities until the minimum velocity for which
the suspension-line tension ... is non-negative throughout the deployment sequence"),
made exact and differentiable, and applied to each system's main design variable.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np

from deployjax import (
    SYSTEMS,
    Case,
    CaseError,
    check_design_variable,
    get_parameter,
    physical_range,
)

from ._arguments import check_integer, check_positive, require_case
from ._bracket import illinois
from ._evaluator import Evaluator
from ._variables import SYSTEM_VARIABLES, design_variables

#: Each system's main design variable and the bounds searched by default (the first
#: of [`optimize.SYSTEM_VARIABLES`][optimize.SYSTEM_VARIABLES]).
DESIGN_VARIABLES: dict[str, tuple[str, tuple[float, float]]] = {
    system: (path, (low, high))
    for system, ((path, low, high), *_) in SYSTEM_VARIABLES.items()
}


@dataclasses.dataclass(frozen=True)
class MinimumDesign:
    """The smallest value of a design variable that meets the constraints.

    Attributes:
        system: ``"mortar"``, ``"drogue"`` or ``"rocket"``.
        variable: the design variable's parameter path.
        value: the minimum value; ``None`` when no value in the bounds meets even one
            combination of the constraints.
        binding: the constraint whose root is the minimum (``"min_tension"``,
            ``"full_stretch"``, ``"deployment_time"``, ``"reaction_load"``), or
            ``"lower_bound"`` when the lower bound already meets every constraint.
        feasible: whether ``value`` meets every constraint.
        violated: constraints that ``value`` does not meet (they cannot be met
            together with the others anywhere in the bounds).
        margins: every constraint's margin at ``value`` (>= 0: met).
        sensitivities: d value / d parameter for every parameter of the case, by the
            implicit function theorem on the binding constraint (empty when
            ``binding`` is ``"lower_bound"`` or there is no value).
        bounds: the bounds searched.
        bounds_source: where they came from: ``"system"`` (the system's built-in
            bounds, [`DESIGN_VARIABLES`][optimize.DESIGN_VARIABLES]), ``"case"`` (the
            case's ``[[optimize.variables]]``), ``"given"`` (the caller's), or
            ``"derived"`` (a decade either side of the case's value, within the
            parameter's physical range: a variable with no bounds of its own);
            ``"<source>+given"`` when the caller gave one bound and the other came from
            ``<source>``.
        evaluations: simulations run.
    """

    system: str
    variable: str
    value: float | None
    binding: str | None
    feasible: bool
    violated: tuple[str, ...]
    margins: dict[str, float]
    sensitivities: dict[str, float]
    bounds: tuple[float, float]
    evaluations: int
    bounds_source: str = "system"

    def to_json(self) -> dict:
        """The ``deployjax minimum --json`` object."""
        return {
            "system": self.system,
            "variable": self.variable,
            "value": self.value,
            "binding": self.binding,
            "feasible": self.feasible,
            "violated": list(self.violated),
            "margins": self.margins,
            "sensitivities": self.sensitivities,
            "bounds": list(self.bounds),
            "bounds_source": self.bounds_source,
        }


class _Margins:
    """The margins with the variable set to a value, and their derivatives
    (memoised), from the program every design question shares
    (`optimize._evaluator.Evaluator`): one tangent, along the variable, per
    value of the root finding; every parameter's derivative only at the answer."""

    def __init__(self, case: Case, variable: str):
        self.evaluator = Evaluator(case)
        self.variable = variable
        self.cache: dict[float, dict[str, float]] = {}

    def jacobian(self, value: float) -> dict[str, dict[str, float]]:
        """d margin / d parameter at ``value``, by margin and path."""
        _, jacobian, _ = self.evaluator.jacobian(
            self.evaluator.with_values({self.variable: value})
        )
        paths, outputs = self.evaluator.paths, self.evaluator.outputs
        return {
            name: {
                p: float(jacobian[outputs.index(name), j]) for j, p in enumerate(paths)
            }
            for name in self.evaluator.constraints
        }

    def __call__(self, value: float) -> dict[str, float]:
        if value not in self.cache:
            values = self.evaluator.with_values({self.variable: value})
            out, _, _ = self.evaluator.along(values, self.variable)
            outputs = self.evaluator.outputs
            self.cache[value] = {
                c: float(out[outputs.index(c)]) for c in self.evaluator.constraints
            }
        return self.cache[value]


#: A variable with no bounds of its own is searched this factor either side of its
#: value in the case.
DERIVED_BOUNDS_FACTOR = 10.0


def _search_bounds(
    case: Case,
    system: str,
    variable: str | None,
    bounds: tuple[float | None, float | None] | None,
) -> tuple[str, tuple[float, float], str]:
    """The variable, the bounds searched and where they came from; ``ValueError``
    (`deployjax.CaseError`, naming ``variable`` or ``bounds``) for a path that
    cannot be a design variable of ``system`` or bounds outside its range."""
    own = {v.parameter: v for v in design_variables(case, system)}
    if variable is None:
        variable = next(iter(own))  # the main one (the case may override its bounds)
    given_low, given_high = bounds if bounds is not None else (None, None)
    check_design_variable(case, variable, given_low, given_high, where="variable")
    table = variable.split(".")[0]
    if table in SYSTEMS and table != system:
        raise CaseError(
            "variable.parameter",
            f"{variable!r} is not read by the {system} system (its design variables "
            f"are those of [{system}] and the tables every system reads)",
        )
    if variable in own:
        default = (float(own[variable].low), float(own[variable].high))
        in_case = any(v.parameter == variable for v in case.optimize.variables)
        source = "case" if in_case else "system"
    else:
        value = float(get_parameter(case, variable))
        if not value > 0 and (given_low is None or given_high is None):
            raise CaseError(
                "variable.low",
                f"{variable!r} has no built-in bounds and its value in the case "
                f"({value!r}) is not > 0: give both bounds (--low and --high)",
            )
        _, highest = physical_range(variable, type(case.atmosphere).model).closed()
        default = (
            value / DERIVED_BOUNDS_FACTOR,
            min(value * DERIVED_BOUNDS_FACTOR, highest),
        )
        source = "derived"
    if given_low is not None or given_high is not None:
        source = "given" if None not in (given_low, given_high) else source + "+given"
    low = default[0] if given_low is None else float(given_low)
    high = default[1] if given_high is None else float(given_high)
    if not (0 < low < high and math.isfinite(high)):
        raise CaseError(
            "bounds", f"must satisfy 0 < low < high, got {(low, high)} for {variable}"
        )
    return variable, (low, high), source


def minimum_design(
    case: Case,
    *,
    system: str | None = None,
    variable: str | None = None,
    bounds: tuple[float | None, float | None] | None = None,
    grid: int = 24,
    xtol: float = 1e-9,
    sensitivities: bool = True,
) -> MinimumDesign:
    """The smallest value of ``variable`` in ``bounds`` that meets every constraint.

    Args:
        case: the case; its ``[constraints]`` table sets the requirements.
        system: the system to design (default: ``case.deployment.system``).
        variable: the design variable's parameter path (default: the system's, see
            [`DESIGN_VARIABLES`][optimize.DESIGN_VARIABLES]).
        bounds: (low, high) searched; either may be ``None`` (that bound from the
            defaults). Default: the case's ``[[optimize.variables]]`` entry for the
            path, else the system's built-in bounds
            ([`DESIGN_VARIABLES`][optimize.DESIGN_VARIABLES]), else a decade either side
            of the case's value (``bounds_source`` says which).
        grid: geometric grid points that bracket the answer before root finding
            (refined up to `MAX_GRID` points while none meets every constraint).
        xtol: relative tolerance on the value.
        sensitivities: also compute d value / d parameter (one forward-mode
            Jacobian of the margins).

    The grid is scanned for the first point that meets the constraints; between it
    and the grid point before, each constraint that changes from violated to met is
    solved for its root, and the largest root is the minimum (its constraint binds).
    When no grid point meets every constraint, the largest combination that some
    point meets is solved instead and the rest are reported as ``violated``: the
    design is infeasible within the bounds. A feasible island narrower than the grid
    spacing can be missed; raise ``grid`` if the margins are not monotone.

    Sensitivities: at the root, ``m(value, p) = 0`` for the binding margin ``m``, so
    ``d value / d p = -(dm/dp) / (dm/d value)``, for ``full_stretch`` taken at the
    bracket's infeasible end (the margin's continuous side, see
    [`optimize.constraint_margins`][optimize.constraint_margins]).
    """
    require_case(case)
    grid = check_integer("grid", grid, 4, 10000)  # the command line's --grid
    xtol = check_positive("xtol", xtol)
    if system is not None:
        case = case.with_system(system)
    system = case.deployment.system
    variable, (low, high), bounds_source = _search_bounds(
        case, system, variable, bounds
    )
    evaluate = _Margins(case, variable)
    constraints = evaluate.evaluator.constraints

    points, met = _scan(evaluate, constraints, np.geomspace(low, high, grid))
    chosen = _largest_met(met, constraints)
    if chosen is None:
        return MinimumDesign(
            system,
            variable,
            None,
            None,
            False,
            constraints,
            {},
            {},
            (low, high),
            len(evaluate.cache),
            bounds_source,
        )
    indices = [constraints.index(c) for c in chosen]
    first = int(np.argmax(met[:, indices].all(axis=1)))
    value, binding, short_of_it = _root(evaluate, chosen, points, first, xtol)
    margins = evaluate(value)
    violated = tuple(c for c in constraints if margins[c] < 0)
    derivatives: dict[str, float] = {}
    if sensitivities and binding != "lower_bound":
        # Of the binding margin on the side where it is continuous up to the root.
        at = short_of_it if binding == "full_stretch" else value
        derivatives = _sensitivities(evaluate, binding, at)
    return MinimumDesign(
        system=system,
        variable=variable,
        value=float(value),
        binding=binding,
        feasible=not violated and all(margins[c] >= 0 for c in chosen),
        violated=violated,
        margins=margins,
        sensitivities=derivatives,
        bounds=(low, high),
        evaluations=len(evaluate.cache),
        bounds_source=bounds_source,
    )


#: The finest grid `minimum_design` refines to when no point of the given grid meets
#: every constraint (a coarse grid costs evaluations, never the answer).
MAX_GRID = 24 * 2**4


def _scan(
    evaluate: _Margins, constraints: tuple[str, ...], grid: np.ndarray
) -> tuple[list[float], np.ndarray]:
    """The grid points and which constraints each meets (point by constraint). While
    no point meets them all, the grid is refined (a geometric midpoint in every
    interval) up to `MAX_GRID` points, so that a grid too coarse to land in a narrow
    feasible interval gives the same answer as a fine one."""
    points = [float(v) for v in grid]
    met = [[evaluate(v)[c] >= 0 for c in constraints] for v in points]
    while not any(all(row) for row in met) and 2 * len(points) - 1 <= MAX_GRID:
        refined, rows = [], []
        for i, value in enumerate(points):
            if i:
                middle = float(np.sqrt(points[i - 1] * value))
                refined.append(middle)
                rows.append([evaluate(middle)[c] >= 0 for c in constraints])
            refined.append(value)
            rows.append(met[i])
        points, met = refined, rows
    return points, np.array(met)


def _largest_met(
    met: np.ndarray, constraints: tuple[str, ...]
) -> tuple[str, ...] | None:
    """The largest combination of ``constraints`` that some grid point meets
    (``met``: point by constraint), the first of its size; None if none is met."""
    for size in range(len(constraints), 0, -1):
        for subset in itertools.combinations(range(len(constraints)), size):
            if met[:, subset].all(axis=1).any():
                return tuple(constraints[i] for i in subset)
    return None


def _root(
    evaluate: _Margins,
    chosen: tuple[str, ...],
    points: list[float],
    first: int,
    xtol: float,
) -> tuple[float, str, float]:
    """The smallest value that meets every constraint of ``chosen``, ``first``
    being the first grid point that does: the value, the binding constraint and
    the bracket's infeasible end (the value itself at the lower bound)."""
    if first == 0:
        return points[0], "lower_bound", points[0]
    value, after = points[first - 1], points[first]
    binding = chosen[0]
    short_of_it = value
    # A margin need not change sign once between two grid points (a drogue that
    # just fails to stall crawls to the time limit: its deployment time is
    # long there, short on either side), so the largest root is checked and the
    # search goes on above it until every constraint holds at the answer.
    while any(evaluate(value)[c] < 0 for c in chosen):
        brackets = {
            name: illinois(
                # (mypy cannot infer a lambda with a default argument here.)
                lambda v, name=name: evaluate(v)[name],  # type: ignore[misc]
                value,
                after,
                evaluate(value)[name],
                evaluate(after)[name],
                xtol=xtol * after,
            )
            for name in chosen
            if evaluate(value)[name] < 0
        }
        binding = max(brackets, key=lambda name: brackets[name][1])
        short_of_it, value = brackets[binding]  # the bracket's feasible end
    return value, binding, short_of_it


def _sensitivities(evaluate: _Margins, binding: str, at: float) -> dict[str, float]:
    """d value / d parameter of the root of the margin ``binding``, by the implicit
    function theorem, from the margin's derivatives at ``at``: the root itself, or
    for ``full_stretch`` the bracket's short end. The short side's margin (the
    deployed length minus the total length) is continuous up to the root whether
    the run that falls short stalls or meets the time limit; the reached side's rate
    at full stretch jumps at a time-limit threshold (a run that just makes it
    arrives at speed), so its derivatives there are not those of the root."""
    by_path = evaluate.jacobian(at)[binding]
    slope = by_path[evaluate.variable]
    return {
        path: -d / slope for path, d in by_path.items() if path != evaluate.variable
    }
