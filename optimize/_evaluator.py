"""Every deterministic design question's evaluation: a case's objective and
constraint margins, and their derivative along one direction in parameter space
(forward mode, one tangent).

`optimize.minimum_design` (root finding on a margin, then the sensitivities by
the implicit function theorem) and `optimize.optimize_design` (the objective,
the margins and their gradients in the optimizer's coordinates) both call it. The
simulation and its derivative are deployjax's own program for that
(`deployjax.internal.ResultTangent`), the one ``deployjax sensitivities`` uses too;
the objective and the margins, algebra on the case and the run's results, are a
small program of their own, given the results' tangent (the chain rule). A process
that asks several questions of one case structure (several systems' designs,
sensitivities and then a minimum design) compiles the simulation once, and the store
keeps it for the next process. A Jacobian is one call per direction: one tangent
traces and compiles faster than ``jax.jacfwd``'s batch of them, which vmaps the
solver's loops (see docs/performance-history.md), and a minimum design needs the full
Jacobian once, at its answer.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from deployjax import (
    Case,
    set_parameters,
    status_from_code,
    stored_jit,
)
from deployjax.internal import BoundCalls, ResultTangent

from ._constraints import RunResults, constraints_of, margins_from_result
from ._objective import objective


def outputs_of(case: Case) -> tuple[str, ...]:
    """What the program returns for ``case``, in order: the objective (N) and each
    margin of `optimize._constraints.constraints_of`."""
    return ("objective", *constraints_of(case))


@stored_jit(
    name="optimize.margins",
    label="the constraint margins and their derivatives",
)
def _margins(values, direction, results, result_tangent, status, case, paths, names):
    """(objective and margins, their derivative along ``direction``) with the
    parameters ``paths`` set to ``values``, from the run's results ``names``
    (``results``) and their derivative along ``direction``."""

    def outputs(values, results):
        designed = set_parameters(case, dict(zip(paths, values, strict=True)))
        by_name = dict(zip(names, results, strict=True))
        result = RunResults(
            status_from_code(status),
            **{f: by_name[f] for f in RunResults._fields[1:] if f in by_name},
        )
        margins = margins_from_result(designed, result)
        return jnp.stack(
            [objective(designed), *(margins[c] for c in constraints_of(designed))]
        )

    return jax.jvp(outputs, (values, results), (direction, result_tangent))


class Evaluator:
    """The programs for one case (host side).

    Attributes:
        case: the case compiled for: without its study settings, canonical.
        paths: every parameter of `deployjax.parameter_paths` of that case.
        values: their values in the case.
        constraints: the margins the program returns (`constraints_of`).
        outputs: what it returns, in order (`outputs_of`).
    """

    def __init__(self, case: Case):
        self.simulation = ResultTangent(case)
        self.case = self.simulation.case
        self.paths = self.simulation.paths
        self.values = self.simulation.values
        self.constraints = constraints_of(self.case)
        self.outputs = outputs_of(self.case)
        self._margins = BoundCalls(
            _margins, self.case, self.paths, self.simulation.outputs
        )

    def index(self, path: str) -> int:
        """The position of ``path`` in `paths`."""
        return self.simulation.index(path)

    def with_values(self, design: dict[str, float]) -> np.ndarray:
        """`values` with the parameters of ``design`` replaced."""
        return self.simulation.with_values(design)

    def __call__(self, values: np.ndarray, direction: np.ndarray):
        """(`outputs`, their derivative along ``direction``, ``{"status",
        "min_tension", "deployment_time"}``, ``"snatch_load"`` with a
        ``[snatch]`` table and ``"opening_load"`` with an ``[inflation]`` table)
        as host arrays."""
        point = jnp.asarray(values, float)
        along = jnp.asarray(direction, float)
        names = self.simulation.outputs
        results, tangent, status = self.simulation.on_device(point, along)
        out, out_tangent = self._margins(point, along, results, tangent, status)
        out, out_tangent, results, status = jax.device_get(
            (out, out_tangent, results, status)
        )
        nominal = {"status": np.asarray(status)}
        for name in ("min_tension", "deployment_time", "snatch_load", "opening_load"):
            if name in names:
                nominal[name] = np.asarray(results[names.index(name)])
        return np.asarray(out), np.asarray(out_tangent), nominal

    def along(self, values: np.ndarray, path: str, scale: float = 1.0):
        """`__call__` along one parameter (times ``scale``)."""
        direction = np.zeros(len(self.paths))
        direction[self.index(path)] = scale
        return self(values, direction)

    def jacobian(
        self,
        values: np.ndarray,
        paths: tuple[str, ...] | None = None,
        scales: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """The outputs, d output / d parameter along each of ``paths`` (default:
        every path) times its scale (default 1), an ``(len(outputs), len(paths))``
        array, one call per path; and the run's values (as `__call__`)."""
        paths = self.paths if paths is None else paths
        scales = np.ones(len(paths)) if scales is None else scales
        columns = []
        for path, scale in zip(paths, scales, strict=True):
            out, tangent, nominal = self.along(values, path, scale)
            columns.append(tangent)
        return out, np.stack(columns, axis=1), nominal

    def precompile(self) -> None:
        """Trace the program now and compile it in a background thread
        (`deployjax.StoredFunction.precompile`), unless it is in the store."""
        self.simulation.precompile()
