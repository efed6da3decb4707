"""The trade study: every system designed for the same case, and one recommended,
as the report's SELECTION and Discussion sections reason; and sweeps that show the
report's general rules as curves."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

import numpy as np

from deployjax import SYSTEMS, Case, get_parameter, set_parameters

from ._constraints import MARGIN_UNITS
from ._optimizer import Iteration, OptimizedDesign, optimize_design
from ._problem import DesignProblem
from ._sweeps import SWEEPS
from ._table import margin_notes, margin_rows, parameter_label, text_table, wrapped
from ._variables import design_variables


def _systems(case: Case, systems: Sequence[str] | None) -> tuple[str, ...]:
    if systems is None:
        return tuple(s for s in SYSTEMS if getattr(case, s) is not None)
    for system in systems:
        if system not in SYSTEMS:
            raise ValueError(
                f"unknown system {system!r}; systems: {', '.join(SYSTEMS)}"
            )
        if getattr(case, system) is None:
            raise ValueError(f"the case has no [{system}] table")
    return tuple(systems)


def _describe_violations(design: OptimizedDesign) -> str:
    return ", ".join(
        # The unit without its parenthetical remark: "m/s (m when short ...)".
        f"{c} by {-design.margins[c]:.4g} {MARGIN_UNITS[c].split(' (')[0]}"
        for c in design.violated
    )


def _verified(design: OptimizedDesign) -> str:
    """The verification of a robust design: estimate [95 % interval] verdict."""
    if design.robust is None:
        return ""
    check = design.robust["verification"]
    low, high = check["ci95"]
    return f"{check['estimate']:.3g} [{low:.3g}, {high:.3g}] {check['verdict']}"


def _iterations(design: OptimizedDesign) -> str:
    n = design.iterations
    return f"{n} iteration" + ("" if n == 1 else "s")


def _feasible_cell(design: OptimizedDesign) -> str:
    if design.feasible:
        return "yes"
    return "NO" if design.converged else "not found yet"


def recommend(designs: dict[str, OptimizedDesign]) -> tuple[str | None, list[str]]:
    """The recommended system (the lightest feasible one) and the reasons, one
    sentence per system, in the report's terms."""
    feasible = {s: d for s, d in designs.items() if d.feasible}
    reasons = []
    ranked = sorted(feasible, key=lambda s: feasible[s].objective)
    chosen = ranked[0] if ranked else None
    for system, design in designs.items():
        if not design.feasible and not design.converged:
            reasons.append(
                f"{system}: undecided: the optimizer stopped at its budget "
                f"({_iterations(design)}) before finding a feasible design "
                f"({_describe_violations(design)} at the best design so far); raise "
                "--max-iterations"
            )
            continue
        if not design.feasible:
            reasons.append(
                f"{system}: infeasible within the design bounds ({_describe_violations(design)} "
                f"at the best design found)"
            )
            continue
        binding = ", ".join(design.active) or (
            "no constraint (a bound)" if design.converged else "none yet"
        )
        text = (
            f"{system}: {design.objective:.4g} N "
            f"(hardware {design.objective - design.weight['structure']:.4g} N, "
            f"reaction-load structure {design.weight['structure']:.4g} N; "
            f"binding: {binding}; deployment time {design.deployment_time:.3g} s"
            + (
                ""
                if design.snatch_load is None
                else f"; snatch load {design.snatch_load:.4g} N"
            )
            + (
                ""
                if design.opening_load is None
                else f"; opening load {design.opening_load:.4g} N"
            )
            + ")"
        )
        if design.at_bounds:
            text += f"; at a bound: {', '.join(design.at_bounds)}"
        if not design.converged:
            text += (
                f"; NOT CONVERGED (stopped at its budget, {_iterations(design)}): "
                "the optimum may be lighter"
            )
        if design.robust is not None:
            text += (
                f"; P(failure) <= {design.robust['failure_probability']:g} required, "
                f"independent Monte Carlo {_verified(design)}"
            )
        reasons.append(text)
    unconverged = [s for s, d in designs.items() if not d.converged]
    if chosen is None:
        line = "no system meets every constraint within its design bounds"
        if unconverged:
            line = (
                "no recommendation: no feasible design found, and the optimizer did "
                f"not converge for {', '.join(unconverged)}"
            )
    else:
        line = f"recommended: {chosen}, the lightest system that meets every constraint"
        if len(ranked) > 1:
            second = ranked[1]
            saving = feasible[second].objective - feasible[chosen].objective
            line += f" ({saving:.4g} N lighter than {second})"
        if unconverged:
            line += (
                f"; PROVISIONAL: the optimizer did not converge for "
                f"{', '.join(unconverged)} (raise --max-iterations)"
            )
    reasons.insert(0, line)
    return chosen, reasons


@dataclasses.dataclass(frozen=True)
class TradeStudy:
    """Every system's optimized design and the recommendation.

    Attributes:
        case_name: the case's name.
        designs: system -> [`OptimizedDesign`][optimize.OptimizedDesign].
        recommended: the lightest feasible system, ``None`` if none is feasible.
        reasons: the recommendation, then one sentence per system.
    """

    case_name: str
    designs: dict[str, OptimizedDesign]
    recommended: str | None
    reasons: list[str]

    def to_json(self) -> dict:
        """The ``deployjax trade --json`` object."""
        return {
            "case": self.case_name,
            "systems": {s: d.to_json() for s, d in self.designs.items()},
            "recommended": self.recommended,
            "converged": all(d.converged for d in self.designs.values()),
            "reasons": self.reasons,
        }

    def rows(self) -> list[tuple[str, list[str]]]:
        """The table: (row label with its unit, one cell per system)."""
        designs = list(self.designs.values())
        parameters = dict.fromkeys(p for d in designs for p in d.design)
        rows = [
            (
                parameter_label(p),
                [f"{d.design[p]:.5g}" if p in d.design else "" for d in designs],
            )
            for p in parameters
        ]
        rows += [
            ("feasible", [_feasible_cell(d) for d in designs]),
            ("converged", ["yes" if d.converged else "NO" for d in designs]),
            ("total weight (N)", [f"{d.objective:.4g}" for d in designs]),
        ]
        components = sorted({k for d in designs for k in d.weight if k != "total"})
        for k in components:
            rows.append(
                (
                    f"  {k} (N)",
                    [f"{d.weight[k]:.4g}" if k in d.weight else "" for d in designs],
                )
            )
        rows += [
            ("reaction load (N)", [f"{d.reaction_load:.4g}" for d in designs]),
            ("deployment time (s)", [f"{d.deployment_time:.4g}" for d in designs]),
            ("minimum tension (N)", [f"{d.min_tension:.4g}" for d in designs]),
        ]
        for label, field in (
            ("snatch load (N)", "snatch_load"),
            ("opening load (N)", "opening_load"),
        ):
            loads = [getattr(d, field) for d in designs]
            if any(load is not None for load in loads):
                rows.append((label, ["" if v is None else f"{v:.4g}" for v in loads]))
        rows.append(("status", [d.status for d in designs]))
        rows += margin_rows(designs)
        if any(d.robust is not None for d in designs):
            rows.append(
                (
                    "P(failure) verified",
                    [_verified(d) for d in designs],
                )
            )
        return rows

    def table(self) -> str:
        """The table as aligned text (100 columns for the three systems), with the
        footnotes of its margin rows."""
        notes = margin_notes(list(self.designs.values()))
        text = text_table(list(self.designs), self.rows())
        return "\n".join([text, *map(wrapped, notes)])

    def markdown(self) -> str:
        """The table and the reasons as Markdown."""
        lines = [f"# Trade study: {self.case_name}", ""]
        lines.append("| | " + " | ".join(self.designs) + " |")
        lines.append("|---" * (len(self.designs) + 1) + "|")
        lines += [
            f"| {label.strip()} | " + " | ".join(row) + " |"
            for label, row in self.rows()
        ]
        notes = margin_notes(list(self.designs.values()))
        lines += ["", *(n.replace("*", "\\*") for n in notes)] if notes else []
        lines += ["", "## Recommendation", ""] + [f"- {r}" for r in self.reasons]
        return "\n".join(lines) + "\n"


def prepare_trade(
    case: Case, systems: Sequence[str] | None = None, *, designs: bool = False
) -> None:
    """Trace every system's evaluator (the programs of a deterministic
    [`trade_study`][optimize.trade_study]) and, with ``designs``, the simulation with
    time histories of every system's design (those of the trade report's figures):
    XLA compiles each in a background thread while the next is traced (tracing holds
    the GIL, compiling does not). The evaluators first, the largest first (more
    design variables: a wider Jacobian), so that the optimization can start
    earliest. Programs already stored are loaded instead."""
    from deployjax.internal import prepare_simulation

    problems = []
    for system in _systems(case, systems):
        with_system = case.with_system(system)
        variables = tuple(design_variables(with_system, system))
        problems.append(DesignProblem(with_system, variables))
    for problem in sorted(problems, key=lambda p: -len(p.paths)):
        problem.precompile()
    if designs:
        for problem in problems:
            prepare_simulation(problem.original)


def trade_study(
    case: Case,
    *,
    systems: Sequence[str] | None = None,
    callback: Callable[[str, Iteration], None] | None = None,
    verification_callback: Callable[[str, int, int], None] | None = None,
    starts: dict[str, dict[str, float]] | None = None,
    **options,
) -> TradeStudy:
    """Optimize every system of the case (those with a table, or ``systems``) with
    [`optimize_design`][optimize.optimize_design] and recommend the lightest feasible
    one.

    Args:
        case: the case.
        systems: the systems to compare (default: every system the case has a table
            for).
        callback: called with (system, [`Iteration`][optimize.Iteration]) at every
            iteration.
        verification_callback: robust designs: called with (system, samples done,
            samples) during each verifying Monte-Carlo run.
        starts: optional starting designs by system (as ``optimize_design``'s
            ``start``).
        **options: passed to [`optimize_design`][optimize.optimize_design].
    """
    systems = _systems(case, systems)
    if options.get("failure_probability") is None and "variables" not in options:
        prepare_trade(case, systems)
    designs = {}
    for system in systems:
        step = None if callback is None else (lambda it, s=system: callback(s, it))
        verify = (
            None
            if verification_callback is None
            else (lambda done, total, s=system: verification_callback(s, done, total))
        )
        designs[system] = optimize_design(
            case,
            system=system,
            start=(starts or {}).get(system),
            callback=step,
            verification_callback=verify,
            **options,
        )
    chosen, reasons = recommend(designs)
    return TradeStudy(case.name, designs, chosen, reasons)


@dataclasses.dataclass(frozen=True)
class Sweep:
    """System weights against one case parameter.

    Attributes:
        name: the sweep (a key of [`SWEEPS`][optimize.SWEEPS]).
        label: the axis label.
        values: the swept values.
        weights: system -> optimized weight at each value (N; NaN where infeasible).
        feasible: system -> whether the design at each value is feasible.
        recommended: the recommended system at each value (``None``: none feasible).
        studies: the trade study at each value.
    """

    name: str
    label: str
    values: list[float]
    weights: dict[str, list[float]]
    feasible: dict[str, list[bool]]
    recommended: list[str | None]
    studies: list[TradeStudy] = dataclasses.field(repr=False)

    def to_json(self) -> dict:
        return {
            "sweep": self.name,
            "label": self.label,
            "values": self.values,
            "weights": {
                s: [None if np.isnan(w) else w for w in ws]
                for s, ws in self.weights.items()
            },
            "feasible": self.feasible,
            "recommended": self.recommended,
        }


def _swept_case(case: Case, name: str, value: float) -> Case:
    if name == "ballistic-coefficient":
        # B = m / (C_D A): the vehicle's mass at its own drag area.
        drag_area = float(get_parameter(case, "vehicle.drag_area"))
        return set_parameters(case, {"vehicle.mass": value * drag_area})
    return set_parameters(case, {"constraints.max_deployment_time": value})


def _case_value(case: Case, name: str) -> float:
    if name == "ballistic-coefficient":
        return float(case.vehicle.mass / case.vehicle.drag_area)
    return float(case.constraints.max_deployment_time)


def sweep(
    case: Case,
    name: str,
    values: Sequence[float] | None = None,
    *,
    systems: Sequence[str] | None = None,
    callback: Callable[[int, TradeStudy], None] | None = None,
    **options,
) -> Sweep:
    """A trade study at each value of a swept parameter.

    Args:
        case: the case.
        name: ``"ballistic-coefficient"`` (the vehicle's m / (C_D A), varied through
            ``vehicle.mass``) or ``"deployment-time"`` (``constraints.max_deployment_time``).
        values: the values (default: [`SWEEPS`][optimize.SWEEPS] factors of the case's
            own value).
        systems: as for [`trade_study`][optimize.trade_study].
        callback: called with (index, trade study) after each value.
        **options: passed to [`optimize_design`][optimize.optimize_design].

    Each value starts from the previous value's designs (a warm start); the compiled
    functions are reused, so a sweep costs only iterations.
    """
    if name not in SWEEPS:
        raise ValueError(f"unknown sweep {name!r}; sweeps: {', '.join(SWEEPS)}")
    label, factors = SWEEPS[name]
    if values is None:
        values = [factor * _case_value(case, name) for factor in factors]
    values = [float(v) for v in values]
    if not values or any(not v > 0 for v in values):
        raise ValueError(f"sweep values must be > 0, got {values}")
    studies: list[TradeStudy] = []
    starts = None
    for i, value in enumerate(values):
        study = trade_study(
            _swept_case(case, name, value), systems=systems, starts=starts, **options
        )
        starts = {s: d.design for s, d in study.designs.items() if d.feasible}
        studies.append(study)
        if callback is not None:
            callback(i, study)
    chosen = list(studies[0].designs)
    return Sweep(
        name,
        label,
        values,
        {
            s: [
                st.designs[s].objective if st.designs[s].feasible else float("nan")
                for st in studies
            ]
            for s in chosen
        },
        {s: [st.designs[s].feasible for st in studies] for s in chosen},
        [st.recommended for st in studies],
        studies,
    )
