"""The derivative of a deployment's results along one direction in parameter space:
the one compiled program behind every derivative deployjax and optimize report.

`result_jacobian` (the ``sensitivities`` command) takes one call per parameter, and
`optimize`'s design questions (minimum designs, the optimizer, the trade study) take
their margins' derivatives from the same program (``optimize._evaluator``): for one
case structure a process, or the store (`deployjax._runtime.store`) across processes, compiles it
once for all of them. One tangent traces and compiles faster than ``jax.jacfwd``'s
batch of one per parameter (which vmaps the solver's loops; docs/performance-history.md).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._model.case import Case
from .._model.paths import parameter_paths, set_parameters
from .._runtime.store import BoundCalls, stored_jit
from .simulate import canonical_case, simulate_case
from .status import status_code

#: Every differentiable scalar result of a run, in the order `result_tangent`
#: returns them (`ELASTIC_OUTPUTS` follow with a ``[snatch]`` table).
DIFFERENTIABLE_OUTPUTS: tuple[str, ...] = (
    "deployment_time",
    "rate_at_end",
    "min_tension",
    "deployed_length",
    "vehicle_velocity_at_end",
)


#: The differentiable results of elastic lines (a ``[snatch]`` table).
ELASTIC_OUTPUTS: tuple[str, ...] = (
    "line_stretch_time",
    "line_stretch_load",
    "snatch_load",
)


#: The differentiable results of the inflation (an ``[inflation]`` table).
INFLATION_OUTPUTS: tuple[str, ...] = ("opening_load", "opening_time", "fill_time")


def differentiable_outputs(case: Case) -> tuple[str, ...]:
    """`DIFFERENTIABLE_OUTPUTS`, `ELASTIC_OUTPUTS` when the case has a ``[snatch]``
    table, and `INFLATION_OUTPUTS` when it has an ``[inflation]`` table."""
    return (
        *DIFFERENTIABLE_OUTPUTS,
        *(() if case.snatch is None else ELASTIC_OUTPUTS),
        *(() if case.inflation is None else INFLATION_OUTPUTS),
    )


@stored_jit(name="deployjax.result_tangent", label="the results' derivatives")
def _result_tangent(values, direction, case: Case, paths: tuple[str, ...]):
    """(`differentiable_outputs`, their derivative along ``direction``, the run's
    status code) with the parameters ``paths`` set to ``values`` (forward mode)."""
    from .simulate import FORWARD_MODE

    def outputs(values):
        designed = set_parameters(case, dict(zip(paths, values, strict=True)))
        result = simulate_case(designed, save_series=False, adjoint=FORWARD_MODE)
        out = jnp.stack(
            [getattr(result, name) for name in differentiable_outputs(case)]
        )
        return out, status_code(result.status)

    out, tangent, status = jax.jvp(outputs, (values,), (direction,), has_aux=True)
    return out, tangent, status


class ResultTangent:
    """The program of one case (host side).

    Attributes:
        case: the case compiled for: without its study settings, canonical.
        paths: every parameter of `deployjax.parameter_paths` of that case.
        values: their values in the case.
        outputs: what the program returns, in order (`differentiable_outputs`).
    """

    def __init__(self, case: Case):
        self.case = canonical_case(case.without_study_settings())
        self.outputs = differentiable_outputs(self.case)
        parameters = parameter_paths(self.case)
        self.paths = tuple(parameters)
        self.values = np.array([float(v) for v in parameters.values()])
        self._index = {p: i for i, p in enumerate(self.paths)}
        self._program = BoundCalls(_result_tangent, self.case, self.paths)

    def index(self, path: str) -> int:
        """The position of ``path`` in `paths`."""
        if path not in self._index:
            raise KeyError(f"{path!r} is not a parameter the simulation reads")
        return self._index[path]

    def with_values(self, design: dict[str, float]) -> np.ndarray:
        """`values` with the parameters of ``design`` replaced."""
        values = self.values.copy()
        for path, value in design.items():
            values[self.index(path)] = value
        return values

    def on_device(self, values, direction):
        """(`outputs`, their derivative along ``direction``, the status code) as
        device arrays. The first call finds the program; the next ones reuse it."""
        return self._program(jnp.asarray(values, float), jnp.asarray(direction, float))

    def __call__(self, values: np.ndarray, direction: np.ndarray):
        """(`outputs`, their derivative along ``direction``, the status code) as host
        arrays."""
        out, tangent, status = jax.device_get(self.on_device(values, direction))
        return np.asarray(out), np.asarray(tangent), int(np.asarray(status))

    def along(self, values: np.ndarray, path: str, scale: float = 1.0):
        """`__call__` along one parameter (times ``scale``)."""
        direction = np.zeros(len(self.paths))
        direction[self.index(path)] = scale
        return self(values, direction)

    def jacobian(self, values: np.ndarray, paths: tuple[str, ...]):
        """(`outputs`, d output / d parameter for each of ``paths``: an
        ``(len(outputs), len(paths))`` array, the status code): one call per path."""
        if not paths:
            out, _, status = self(values, np.zeros(len(self.paths)))
            return out, np.zeros((len(out), 0)), status
        columns = []
        for path in paths:
            out, tangent, status = self.along(values, path)
            columns.append(tangent)
        return out, np.stack(columns, axis=1), status

    def precompile(self) -> None:
        """Trace the program now and compile it in a background thread
        (`deployjax.StoredFunction.precompile`), unless it is in the store."""
        _result_tangent.precompile(
            jnp.asarray(self.values), jnp.zeros(len(self.paths)), self.case, self.paths
        )
