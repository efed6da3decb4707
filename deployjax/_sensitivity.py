"""Derivatives of a deployment's results with respect to every case parameter."""

import equinox as eqx
import jax

from ._case import Case
from ._paths import gradient_by_path
from ._simulate import canonical_case, simulate_case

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
#: Every differentiable scalar result :func:`result_jacobian` returns.
DIFFERENTIABLE_OUTPUTS: tuple[str, ...] = (
    *SENSITIVITY_OUTPUTS,
    "deployed_length",
    "vehicle_velocity_at_end",
)


def _outputs(case: Case):
    result = simulate_case(case, save_series=False)
    return {name: getattr(result, name) for name in DIFFERENTIABLE_OUTPUTS}


@eqx.filter_jit
def result_values(case: Case) -> dict:
    """The scalar results of :data:`DIFFERENTIABLE_OUTPUTS` (jitted)."""
    return _outputs(case)


@eqx.filter_jit
def result_jacobian(case: Case) -> dict:
    """``{output: d output / d case}`` for :data:`DIFFERENTIABLE_OUTPUTS`, each a
    Case-shaped pytree of derivatives, by one reverse-mode pass per output (jitted:
    compiled once per case structure)."""
    return jax.jacrev(_outputs)(case)


def sensitivities(case: Case) -> dict[str, dict[str, float]]:
    """d(output)/d(parameter) for ``deployment_time``, ``rate_at_end`` and
    ``min_tension``, by reverse-mode differentiation through the simulation.

    Returns ``{output: {parameter path: derivative}}`` over every numeric parameter of
    the case that the simulation reads (the active system's table, not the other
    systems' nor ``[constraints]``). Units: output unit per parameter unit.
    """
    jacobian = result_jacobian(canonical_case(case))
    return {
        name: {
            path: value
            for path, value in gradient_by_path(jacobian[name], case).items()
            if not path.startswith(_NOT_REPORTED)
        }
        for name in SENSITIVITY_OUTPUTS
    }


def normalized_sensitivities(
    case: Case, derivatives: dict[str, dict[str, float]], values: dict[str, float]
) -> dict[str, dict[str, float]]:
    """(p / f) df/dp: the relative change of an output per relative change of a
    parameter (dimensionless). Zero where the output or the parameter is zero."""
    from ._paths import get_parameter

    normalized: dict[str, dict[str, float]] = {}
    for name, by_path in derivatives.items():
        f = values[name]
        normalized[name] = {}
        for path, dfdp in by_path.items():
            p = float(get_parameter(case, path))
            normalized[name][path] = p * dfdp / f if f != 0.0 else 0.0
    return normalized
