"""Derivatives of a deployment's results with respect to every case parameter."""

import numpy as np

from .._engine.tangent import DIFFERENTIABLE_OUTPUTS as DIFFERENTIABLE_OUTPUTS
from .._engine.tangent import ELASTIC_OUTPUTS, ResultTangent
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
    `SENSITIVITY_OUTPUTS`, and with a ``[snatch]`` table the line-stretch time,
    the line-stretch load and the snatch load."""
    return (*SENSITIVITY_OUTPUTS, *(() if case.snatch is None else ELASTIC_OUTPUTS))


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
        (`._tangent`: compiled once per case structure, shared with optimize's
        design questions and kept across processes, `._store`).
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
    ``[snatch]`` table, `sensitivity_outputs`), by forward-mode
    differentiation through the simulation.

    Returns ``{output: {parameter path: derivative}}`` over every numeric parameter of
    the case that the simulation reads (the active system's table, not the other
    systems' nor ``[constraints]``). Units: output unit per parameter unit.
    """
    _, jacobian, _ = result_jacobian(case)
    return {name: jacobian[name] for name in sensitivity_outputs(case)}


def normalized_sensitivities(
    case: Case, derivatives: dict[str, dict[str, float]], values: dict[str, float]
) -> dict[str, dict[str, float]]:
    """(p / f) df/dp: the relative change of an output per relative change of a
    parameter (dimensionless). Zero where the output or the parameter is zero."""
    normalized: dict[str, dict[str, float]] = {}
    for name, by_path in derivatives.items():
        f = values[name]
        normalized[name] = {}
        for path, dfdp in by_path.items():
            p = float(get_parameter(case, path))
            normalized[name][path] = p * dfdp / f if f != 0.0 else 0.0
    return normalized
