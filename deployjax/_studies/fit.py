"""Appendix C's fit of the unfurling resistance (eq. (8)) to a ground-test record: each section's F_fr and K by least squares through the simulation, with their 1-sigma errors."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._casefile.measurements import check_record
from .._engine.simulate import simulate_case
from .._model.case import Case
from .._runtime.keys import XLA_DEFAULTS
from .._runtime.store import stored_jit
from .groundtest import GROUND_TEST, check_ground_test_case

# --------------------------------------------------------------------------------------
# Least squares over the whole history.
# --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class FittedSection:
    """The fitted unfurling resistance of one section, with standard errors."""

    name: str
    index: int
    friction: float
    friction_std: float
    pressure_parameter: float
    pressure_parameter_std: float


@dataclasses.dataclass(frozen=True)
class FitResult:
    """The least-squares fit of F_fr and K to a measured ground test.

    Attributes:
        sections: one entry per section the data covers.
        case: the case with the fitted values.
        residual_rms: RMS of the position residuals (m).
        rate_residual_rms: RMS of the rate residuals (m/s), or None without rates.
        points: number of measured points used.
        covariance: covariance of (F_fr, K) of the fitted sections, in that order
            per section.
        time, residuals: the position residuals x_model - x_measured (s, m).
        converged: whether Levenberg-Marquardt met its tolerance at a minimum: the
            fit works on the parameters' logarithms, whose gradient also vanishes as
            a parameter goes to zero; a stop where one Gauss-Newton step in the
            parameters themselves would change one by more than `STALL_STEP`
            times its value is not one.
        stalled: the fit stopped short of a minimum that way (``converged`` is
            False): start from values nearer the data's.
        iterations: solver steps taken.
    """

    sections: tuple[FittedSection, ...]
    case: Case
    residual_rms: float
    rate_residual_rms: float | None
    points: int
    covariance: np.ndarray
    time: np.ndarray
    residuals: np.ndarray
    converged: bool
    iterations: int
    stalled: bool = False

    def text(self, case_name: str, measurements: str) -> str:
        """The fit for a person (``fit``): each section's F_fr and K with their
        1-sigma errors, the residuals, and a warning if it did not converge."""
        fit = self
        lines: list[str] = []
        lines.append(
            f"case: {case_name}   measurements: {measurements} ({fit.points} points)"
        )
        lines.append(
            "unfurling resistance, eq. (8), fitted by least squares (1-sigma errors):"
        )
        width = max(len(s.name) for s in fit.sections)
        for s in fit.sections:
            lines.append(
                f"  {s.name:<{width}}  F_fr = {s.friction:11.5g} +- {s.friction_std:.3g} N"
                f"   K = {s.pressure_parameter:11.5g} +- {s.pressure_parameter_std:.3g} s/m"
            )
        lines.append(f"position residual RMS: {fit.residual_rms:.4g} m")
        if fit.rate_residual_rms is not None:
            lines.append(f"rate residual RMS:     {fit.rate_residual_rms:.4g} m/s")
        if fit.stalled:
            lines.append(
                "warning: the fit stopped short of a minimum, with a parameter near "
                "zero where a fit of the logarithms cannot move it: start from "
                "values nearer the data's"
            )
        elif not fit.converged:
            lines.append(
                f"warning: the fit did not converge in {fit.iterations} iterations"
            )
        return "\n".join(lines)

    def to_json(self) -> dict:
        """The ``deployjax fit --json`` object."""
        return {
            "sections": [
                {
                    "name": s.name,
                    "friction": {"value": s.friction, "std": s.friction_std},
                    "pressure_parameter": {
                        "value": s.pressure_parameter,
                        "std": s.pressure_parameter_std,
                    },
                }
                for s in self.sections
            ],
            "residual_rms": self.residual_rms,
            "rate_residual_rms": self.rate_residual_rms,
            "points": self.points,
            "converged": self.converged,
            "stalled": self.stalled,
            "iterations": self.iterations,
        }


def covered_sections(case: Case, x_max: float) -> list[int]:
    """Indices of the sections whose unfurling the data reach (start < x_max)."""
    lengths = np.asarray(case.parachute.lengths)
    starts = np.cumsum(lengths) - lengths
    return [i for i, start in enumerate(starts) if start < x_max]


def _with_parameters(case: Case, indices, friction, pressure_parameter) -> Case:
    def where(c):
        return tuple(c.parachute.sections[i].friction for i in indices) + tuple(
            c.parachute.sections[i].pressure_parameter for i in indices
        )

    values = tuple(friction) + tuple(pressure_parameter)
    return eqx.tree_at(where, case, values)


#: The relative change of a parameter that one Gauss-Newton step in the parameters
#: themselves would still make, above which a stop is not a minimum. The fit works
#: on log F_fr and log K, whose gradient vanishes as a parameter goes to zero: a
#: start far below the data's values can stop there with the other parameter
#: absorbing the resistance (measured: a start of 1e-3 N and 1e-7 s/m on sections
#: of 30 and 60 N, 2e-4 and 4e-4 s/m stopped at 0.001 N, "converged", where the
#: step would multiply F_fr by about 6e4; at the converged fits of the tests'
#: records it is 2e-4 of the parameters or less).
STALL_STEP = 1.0


def _gauss_newton_step(residuals, jacobian, physical) -> float:
    """The largest relative change ``|delta p_i| / |p_i|`` of one Gauss-Newton step
    ``J delta = -r`` at ``physical`` (the columns scaled to unit norm for the least
    squares: F_fr and K differ by orders of magnitude). NaN where the residuals or
    the Jacobian are not finite (LAPACK's least squares would raise; the fit's
    covariance is NaN there too)."""
    r, jac = np.asarray(residuals), np.asarray(jacobian)
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(jac))):
        return float("nan")
    norms = np.linalg.norm(jac, axis=0)
    norms = np.where(norms > 0, norms, 1.0)
    step = np.linalg.lstsq(jac / norms[None, :], -r, rcond=None)[0] / norms
    return float(np.max(np.abs(step) / np.abs(np.asarray(physical))))


def _check_start(case: Case, indices: Sequence[int]) -> None:
    """A fit starts from the case's F_fr and K of the covered sections: each must be
    positive (and finite), since the fit works on their logarithms."""
    from .._casefile.errors import CaseError

    for i in indices:
        section = case.parachute.sections[i]
        for key in ("friction", "pressure_parameter"):
            value = float(getattr(section, key))
            if not (np.isfinite(value) and value > 0):
                raise CaseError(
                    f"parachute.sections[{i}].{key}",
                    f"the fit's starting guess must be positive (it fits the "
                    f"logarithm), got {value:g}",
                )


class _Data(eqx.Module):
    time: jax.Array
    x: jax.Array
    rate: jax.Array | None


def _model(case, indices, data: _Data, physical):
    n = len(indices)
    fitted = _with_parameters(case, indices, physical[:n], physical[n:])
    from .._engine.simulate import FORWARD_MODE

    result = simulate_case(
        fitted,
        save_series=False,
        dynamics=GROUND_TEST,
        sample_times=data.time,
        adjoint=FORWARD_MODE,
    )
    assert result.samples is not None  # (sample_times were given)
    return result.samples.state[:, 0], result.samples.state[:, 1]


def _residuals(case, indices, data: _Data, physical, weights):
    return _weighted(data, weights, *_model(case, indices, data, physical))


def _weighted(data: _Data, weights, model_x, model_rate):
    """Model minus data, positions then (with rates) rates, each times its weight."""
    position = (model_x - data.x) * weights[0]
    if data.rate is None:
        return position
    return jnp.concatenate([position, (model_rate - data.rate) * weights[1]])


# The fit compiles with XLA's default options, not the store's
# `CPU_COMPILER_OPTIONS`: with the classic emitters' other rounding,
# Levenberg-Marquardt stops at values 3e-9 (relative) away, and a fit should give
# the same numbers whatever compiles it faster.
@stored_jit(
    name="deployjax.fit_solve",
    cpu_options=XLA_DEFAULTS,
    label="the resistance fit",
)
def _solve(case, indices, data, start, weights, solver, max_steps):
    import optimistix as optx

    solution: optx.Solution = optx.least_squares(
        lambda u, w: _residuals(case, indices, data, jnp.exp(u), w),
        solver,
        start,
        args=weights,
        max_steps=max_steps,
        throw=False,
    )
    return solution.value, solution.result, solution.stats["num_steps"]


@stored_jit(
    name="deployjax.fit_model",
    cpu_options=XLA_DEFAULTS,
    label="the fitted model's ground test",
)
def _evaluate(case, indices, data, physical, weights):
    """At ``physical`` (F_fr then K of the covered sections): the weighted residuals,
    their Jacobian (forward mode), and the model's x(t) and rate at the data's
    times, in one compiled program (called outside one, the simulation's loop
    would be compiled again at every call)."""

    def residuals(p):
        model = _model(case, indices, data, p)
        r = _weighted(data, weights, *model)
        return r, (r, model)  # (differentiated, auxiliary)

    jacobian, (r, (model_x, model_rate)) = jax.jacfwd(residuals, has_aux=True)(physical)
    return r, jacobian, model_x, model_rate


def _covariance(residuals, jacobian, physical) -> tuple[np.ndarray, np.ndarray]:
    """``cov = s^2 (J^T J)^-1`` at the optimum, with ``s^2`` the residual variance,
    and the standard errors (its diagonal's square roots)."""
    r, jac = np.asarray(residuals), np.asarray(jacobian)
    dof = max(len(r) - len(np.asarray(physical)), 1)
    variance = float(r @ r) / dof
    # Scale the columns first: F_fr (~10 N) and K (~1e-4 s/m) differ by orders of
    # magnitude, and an unscaled J^T J is too ill-conditioned to invert accurately.
    scale = np.abs(np.asarray(physical))
    scaled = jac * scale[None, :]
    covariance = variance * np.linalg.inv(scaled.T @ scaled) * np.outer(scale, scale)
    return covariance, np.sqrt(np.clip(np.diag(covariance), 0.0, None))


def _fitted_sections(case: Case, indices, physical, std) -> tuple[FittedSection, ...]:
    """The fitted F_fr and K (``physical``: F_fr then K of the sections ``indices``)
    with their standard errors ``std``, one entry per section."""
    n = len(indices)
    return tuple(
        FittedSection(
            name=case.parachute.sections[i].name,
            index=i,
            friction=float(physical[j]),
            friction_std=float(std[j]),
            pressure_parameter=float(physical[n + j]),
            pressure_parameter_std=float(std[n + j]),
        )
        for j, i in enumerate(indices)
    )


def fit_resistance(
    case: Case,
    time,
    x,
    rate=None,
    *,
    max_steps: int = 100,
    rtol: float = 1e-8,
    atol: float = 1e-10,
) -> FitResult:
    """Fit F_fr and K of every section the data cover to a measured ground test.

    Minimises the squared differences between the ground-test simulation (eq. C1,
    [`simulate_ground_test`][deployjax.simulate_ground_test]) and the measured positions
    x(t) (and, when given, rates), over F_fr and K of each covered section at once. The
    section parameters in ``case`` are the starting guesses (positive). Levenberg-Marquardt
    (optimistix) on log F_fr and log K, with forward-mode derivatives through the ODE
    solve. Standard errors come from the Jacobian at the optimum: ``cov = s^2 (J^T J)^-1`` with ``s^2`` the
    residual variance. With rates, positions and rates are weighted by the inverse of
    their residual RMS from a first, positions-only fit.

    Raises a `MeasurementError` for a record that breaks `check_record`'s rules, and
    a `CaseError` naming the key for a starting F_fr or K that is not positive.
    """
    check_ground_test_case(case)
    total_length = float(case.parachute.total_length)
    check_record(time, x, rate, total_length=total_length, name="measurements")
    time = np.asarray(time, dtype=float)
    x = np.asarray(x, dtype=float)
    indices: Sequence[int] = covered_sections(case, float(np.max(x)))
    _check_start(case, indices)
    n = len(indices)
    data = _Data(
        time=jnp.asarray(time),
        x=jnp.asarray(x),
        rate=None if rate is None else jnp.asarray(rate, dtype=float),
    )
    indices = tuple(indices)
    import optimistix as optx

    solver: optx.LevenbergMarquardt = optx.LevenbergMarquardt(rtol=rtol, atol=atol)

    start_physical = jnp.concatenate(
        [
            jnp.stack([case.parachute.sections[i].friction for i in indices]),
            jnp.stack([case.parachute.sections[i].pressure_parameter for i in indices]),
        ]
    )
    start = jnp.log(start_physical)
    weights = jnp.ones(2)
    log_params, result, steps = _solve(
        case, indices, data, start, weights, solver, max_steps
    )
    if rate is not None:
        _, _, model_x, model_rate = _evaluate(
            case, indices, data, jnp.exp(log_params), weights
        )
        position_rms = float(jnp.sqrt(jnp.mean((model_x - data.x) ** 2)))
        rate_rms = float(jnp.sqrt(jnp.mean((model_rate - data.rate) ** 2)))
        weights = jnp.asarray(
            [1.0 / max(position_rms, 1e-12), 1.0 / max(rate_rms, 1e-12)]
        )
        log_params, result, more = _solve(
            case, indices, data, log_params, weights, solver, max_steps
        )
        steps = steps + more

    physical: jax.Array | np.ndarray = jnp.exp(log_params)
    residuals, jacobian, model_x, model_rate = _evaluate(
        case, indices, data, physical, weights
    )
    covariance, std = _covariance(residuals, jacobian, physical)
    stalled = _gauss_newton_step(residuals, jacobian, physical) > STALL_STEP
    physical = np.asarray(physical)
    model_x, model_rate = np.asarray(model_x), np.asarray(model_rate)
    sections = _fitted_sections(case, indices, physical, std)
    position_residuals = model_x - x
    return FitResult(
        sections=sections,
        case=_with_parameters(case, indices, physical[:n], physical[n:]),
        residual_rms=float(np.sqrt(np.mean(position_residuals**2))),
        rate_residual_rms=None
        if rate is None
        else float(np.sqrt(np.mean((model_rate - np.asarray(rate)) ** 2))),
        points=len(x),
        covariance=covariance,
        time=time,
        residuals=position_residuals,
        converged=bool(result == optx.RESULTS.successful) and not stalled,
        iterations=int(steps),
        stalled=stalled,
    )
