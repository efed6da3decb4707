"""The value of one result of a deployment and its gradient with respect to every
parameter the simulation reads, from one stored program.

``jax.grad`` of `simulate_case` works (reverse mode, through diffrax's
checkpointed loop), but on the default case its program costs 9-16 times the value
and its tracing about 20 s in every process (the persistent cache keeps the XLA
executable, not the trace). `gradient` answers the same question from a program
that pushes one tangent per parameter through the solve at once (forward mode,
vmapped over the parameters: the primal is computed once, and every step's
tangents of all the parameters are one batched operation), 6-11 times the cost of
the value on the default case (docs/performance.md, "Gradients";
`benchmarks/gradient_cost.py`), and the program is kept by the store
(`deployjax._runtime.store`): a later process loads it instead of tracing it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .._engine.simulate import canonical_case, simulate_case
from .._engine.status import status_code, status_name
from .._engine.tangent import differentiable_outputs
from .._model.case import Case, require_case
from .._model.paths import parameter_paths, set_parameters
from .._runtime.store import stored_jit
from .sensitivity import reported_paths


@stored_jit(name="deployjax.gradient", label="the gradient")
def _value_and_gradient(values, case: Case, paths: tuple[str, ...], output: str):
    """(``output``, its derivatives with respect to ``paths``, the run's status
    code) with the parameters ``paths`` set to ``values``: forward mode along every
    unit direction at once."""
    from .._engine.simulate import FORWARD_MODE

    def result(values):
        designed = set_parameters(case, dict(zip(paths, values, strict=True)))
        run = simulate_case(designed, save_series=False, adjoint=FORWARD_MODE)
        return getattr(run, output), status_code(run.status)

    def along(direction):
        return jax.jvp(result, (values,), (direction,), has_aux=True)

    # The value and the status depend on the primal alone: computed once.
    return jax.vmap(along, out_axes=(None, 0, None))(jnp.eye(len(paths)))


@dataclasses.dataclass(frozen=True)
class Gradient:
    """One result of a deployment and its gradient (`gradient`).

    Attributes:
        output: the result's name (one of `differentiable_outputs`).
        value: its value, in its unit (``min_tension``: N, ``deployment_time``: s).
        status: the run's status name (``"full_stretch"``, ``"stall"``, ...).
        derivatives: ``{parameter path: d value / d parameter}``, in the value's
            unit per the parameter's unit; NaN where the value is NaN (the snatch
            load of a run that stopped short of line stretch).
    """

    output: str
    value: float
    status: str
    derivatives: dict[str, float]


def gradient(
    case: Case, output: str = "min_tension", paths: Sequence[str] | None = None
) -> Gradient:
    """The value of one result of ``case``'s deployment and its exact derivatives.

    The same numbers as ``jax.value_and_grad`` of
    ``simulate_case(case).<output>`` (reverse mode; within 1e-10 relative on the
    default case, measured 5e-15 to 6e-12, `tests/test_gradient.py`), from a
    compiled program kept on
    disk with `enable_cache`: forward mode with one tangent per parameter in one
    batched solve, 6-11 times the value's cost on the default case against
    reverse mode's 9-16, and no tracing in a later process (about a second, where
    ``jax.grad`` traces for about 20 s).

    Args:
        case: the case.
        output: the result: one of ``differentiable_outputs(case)``
            (``deployment_time``, ``rate_at_end``, ``min_tension``,
            ``deployed_length``, ``vehicle_velocity_at_end``; with a ``[snatch]``
            table ``line_stretch_time``, ``line_stretch_load``, ``snatch_load``;
            with an ``[inflation]`` table ``opening_load``, ``opening_time``,
            ``fill_time``).
        paths: the parameters to differentiate with respect to (default: every
            numeric parameter the simulation reads, as `sensitivities` reports
            them). Each distinct tuple is a program of its own.

    Returns:
        A [`Gradient`][deployjax.Gradient].

    Raises:
        ValueError: ``output`` is not a differentiable result of the case, or a
            path is not a parameter the simulation reads.
    """
    require_case(case)
    # The parameters of the case as given (its canonical form may add a leaf: a
    # release load left out, at its default 0, which the case cannot set).
    readable = reported_paths(case)
    case = canonical_case(case.without_study_settings())
    outputs = differentiable_outputs(case)
    if not isinstance(output, str) or output not in outputs:
        raise ValueError(
            f"output: {output!r} is not a differentiable result of this case "
            f"(one of {', '.join(outputs)})"
        )
    if paths is None:
        paths = readable
    elif isinstance(paths, str) or not all(isinstance(p, str) for p in paths):
        raise ValueError("paths: must be a sequence of parameter paths (strings)")
    paths = tuple(paths)
    unknown = [p for p in paths if p not in readable]
    if unknown:
        raise ValueError(
            f"paths: {', '.join(map(repr, unknown))} not a parameter the simulation "
            "of this case reads (see deployjax.parameter_paths)"
        )
    if not paths:
        raise ValueError("paths: empty (name at least one parameter)")
    if len(set(paths)) != len(paths):
        raise ValueError("paths: a parameter is named twice")
    every = parameter_paths(case)
    values = jnp.asarray([float(every[p]) for p in paths], dtype=float)
    value, derivatives, status = jax.device_get(
        _value_and_gradient(values, case, paths, output)
    )
    value = float(value)
    derivatives = np.asarray(derivatives, dtype=float)
    if not np.isfinite(value):
        derivatives = np.full(len(paths), np.nan)
    return Gradient(
        output=output,
        value=value,
        status=status_name(int(status)),
        derivatives={p: float(d) for p, d in zip(paths, derivatives, strict=True)},
    )
