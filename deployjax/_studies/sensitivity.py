"""Derivatives of a deployment's results with respect to every case parameter."""

import dataclasses
import math

import numpy as np

from .._engine.result import json_number
from .._engine.status import STATUS_NAMES
from .._engine.tangent import DIFFERENTIABLE_OUTPUTS as DIFFERENTIABLE_OUTPUTS
from .._engine.tangent import ELASTIC_OUTPUTS, INFLATION_OUTPUTS, ResultTangent
from .._engine.tangent import differentiable_outputs as differentiable_outputs
from .._model.case import Case
from .._model.paths import get_parameter, parameter_paths

#: Parameters whose derivatives are not reported: requirements, solver settings, the
#: weight model and the optimizer's settings, which the simulation does not read.
_NOT_REPORTED = (
    "constraints.",
    "simulation.rtol",
    "simulation.atol",
    "mortar_weight.",
    "optimize.",
    "dispersions[",
)
#: The results whose sensitivities are reported, in order.
SENSITIVITY_OUTPUTS: tuple[str, ...] = ("deployment_time", "rate_at_end", "min_tension")


def sensitivity_outputs(case: Case) -> tuple[str, ...]:
    """The results whose sensitivities `sensitivities` reports for ``case``:
    `SENSITIVITY_OUTPUTS`, with a ``[snatch]`` table the line-stretch time, the
    line-stretch load and the snatch load, and with an ``[inflation]`` table the
    opening load, its time and the fill time."""
    return (
        *SENSITIVITY_OUTPUTS,
        *(() if case.snatch is None else ELASTIC_OUTPUTS),
        *(() if case.inflation is None else INFLATION_OUTPUTS),
    )


def reported_paths(case: Case) -> tuple[str, ...]:
    """The parameters whose derivatives `sensitivities` reports: every numeric
    parameter the simulation of ``case`` reads (its active system's table, not the
    other systems', ``[constraints]`` nor the solver's tolerances)."""
    return tuple(p for p in parameter_paths(case) if not p.startswith(_NOT_REPORTED))


def result_jacobian(
    case: Case, paths: tuple[str, ...] | None = None
) -> tuple[dict[str, float], dict[str, dict[str, float]], int]:
    """The results of `differentiable_outputs` and their derivatives.

    Args:
        case: the case.
        paths: the parameters to differentiate with respect to (default
            `reported_paths`).

    Returns:
        ``(values, jacobian, status)``: ``{output: value}``, ``{output: {path:
        d output / d parameter}}`` and the run's status code, by forward-mode
        differentiation through the simulation, one direction per parameter
        (`deployjax._engine.tangent`: compiled once per case structure, shared with optimize's
        design questions and kept across processes, `deployjax._runtime.store`).
    """
    if paths is None:
        paths = reported_paths(case)
    tangent = ResultTangent(case)
    out, jacobian, status = tangent.jacobian(tangent.values, tuple(paths))
    names = tangent.outputs
    values = {name: float(out[i]) for i, name in enumerate(names)}
    # A result that does not exist (the snatch load of a run short of line
    # stretch, NaN) has no derivatives either.
    by_path = {
        name: {
            p: float(jacobian[i, j]) if np.isfinite(values[name]) else float("nan")
            for j, p in enumerate(paths)
        }
        for i, name in enumerate(names)
    }
    return values, by_path, status


def sensitivities(case: Case) -> dict[str, dict[str, float]]:
    """d(output)/d(parameter) for ``deployment_time``, ``rate_at_end`` and
    ``min_tension`` (and the line-stretch time and load and the snatch load with a
    ``[snatch]`` table, the opening load, its time and the fill time with an
    ``[inflation]`` table: `sensitivity_outputs`), by forward-mode
    differentiation through the simulation, one direction per parameter.

    The program is a stored one (compiled once per case structure and kept on disk
    with `enable_cache`): a later process loads it instead of tracing it, so this is
    the quick way to the gradient of a result in a new process; ``jax.grad`` of
    `simulate_case` gives the same derivatives and is traced in each process.

    Returns ``{output: {parameter path: derivative}}`` over every numeric parameter of
    the case that the simulation reads (the active system's table, not the other
    systems' nor ``[constraints]``). Units: output unit per parameter unit.
    """
    _, jacobian, _ = result_jacobian(case)
    return {name: jacobian[name] for name in sensitivity_outputs(case)}


def normalized_sensitivities(
    case: Case, derivatives: dict[str, dict[str, float]], values: dict[str, float]
) -> dict[str, dict[str, float]]:
    """(p / |f|) df/dp: the change of an output, in units of its own size, per
    relative change of a parameter (dimensionless); = d ln f / d ln p where f > 0,
    and with the sign of df/dp where f < 0 (e.g. a negative minimum tension). Zero
    where the output or the parameter is zero."""
    normalized: dict[str, dict[str, float]] = {}
    for name, by_path in derivatives.items():
        f = values[name]
        normalized[name] = {}
        for path, dfdp in by_path.items():
            p = float(get_parameter(case, path))
            normalized[name][path] = p * dfdp / abs(f) if f != 0.0 else 0.0
    return normalized


@dataclasses.dataclass(frozen=True)
class SensitivityReport:
    """What ``deployjax sensitivities`` reports: the values of
    `sensitivity_outputs` and their derivatives with respect to `reported_paths`.

    Attributes:
        case: the case.
        status: the run's status name.
        values: ``{output: value}``.
        derivatives: ``{output: {path: d output / d parameter}}``.
        reason: why the run has no derivatives (a solver failure, a pack that never
            moved), or None.
    """

    case: Case
    status: str
    values: dict[str, float]
    derivatives: dict[str, dict[str, float]]
    reason: str | None

    @property
    def undefined(self) -> list[str]:
        """The parameters whose derivative of a finite output is not finite (the
        event's derivative does not exist, e.g. a grazing full stretch)."""
        return sorted(
            {
                p
                for name, by_path in self.derivatives.items()
                for p, d in by_path.items()
                if not math.isfinite(d) and math.isfinite(self.values[name])
            }
        )

    def to_json(self) -> dict:
        """The ``sensitivities --json`` object (non-finite numbers as null)."""
        return {
            "status": self.status,
            "values": {k: json_number(v) for k, v in self.values.items()},
            "sensitivities": None
            if self.reason
            else {
                name: {p: json_number(d) for p, d in by_path.items()}
                for name, by_path in self.derivatives.items()
            },
            "reason": self.reason,
        }

    def text(self) -> str:
        """The report for a person: the values, then the normalized sensitivity
        (p/|f|) df/dp of each parameter with the raw df/dp, largest first."""
        case, values, derivatives = self.case, self.values, self.derivatives
        names = list(values)
        lines = [
            f"case: {case.name}   system: {case.deployment.system}   "
            f"status: {self.status}",
            "values: " + ", ".join(f"{k} = {v:.6g}" for k, v in values.items()),
        ]
        if self.reason:
            lines.append(f"no sensitivities: {self.reason}")
            return "\n".join(lines)
        if self.undefined:
            lines.append(
                "undefined (the event's derivative does not exist, e.g. a grazing "
                "full stretch): " + ", ".join(self.undefined)
            )
        normalized = normalized_sensitivities(case, derivatives, values)
        lines.append(
            "normalized sensitivity (p/|f|) df/dp of output f to parameter p (= d ln f "
            "/ d ln p where f > 0; its sign is df/dp's), largest first; raw df/dp in "
            "brackets"
        )
        paths = sorted(
            derivatives[names[0]],
            key=lambda path: (
                -max(
                    abs(normalized[n][path])
                    if math.isfinite(normalized[n][path])
                    else 0.0
                    for n in names
                )
            ),
        )
        width = max(len(path) for path in paths)
        lines.append(f"{'parameter':<{width}}" + "".join(f"  {n:>26}" for n in names))
        for path in paths:
            cells = "".join(
                f"  {normalized[n][path]:>+10.4f} [{derivatives[n][path]:>+12.4e}]"
                for n in names
            )
            lines.append(f"{path:<{width}}{cells}")
        return "\n".join(lines)


def sensitivity_report(case: Case) -> SensitivityReport:
    """`result_jacobian` of ``case`` over `sensitivity_outputs`, with the reason
    when the run's derivatives describe nothing (a failed or unmoved run)."""
    outputs, jacobian, code = result_jacobian(case)
    status = STATUS_NAMES[code]
    names = sensitivity_outputs(case)
    reason = None
    if status == "solver_failure":
        reason = "the ODE solver failed, so the run's results have no derivatives"
    elif outputs["deployment_time"] == 0.0:
        reason = "the run ended at t = 0 (the pack never moved): no derivatives"
    return SensitivityReport(
        case=case,
        status=status,
        values={name: outputs[name] for name in names},
        derivatives={name: jacobian[name] for name in names},
        reason=reason,
    )
