"""The vertical ground test of appendix C: simulate it, and identify the bag's
unfurling resistance (F_fr and K of eq. 8) from a measured motion x(t).

Three ways to get F_fr and K out of a test, from the report's to the modern one:

* `resistance_from_motion`, eq. (C2): the resistance at every measured point,
  from x(t) differentiated numerically.
* `two_point_solution`, eqs. (C4)-(C5): F_fr and K of one interval from the
  resistance at two points. The quadratic behind (C4) has two roots that both fit the
  two points exactly; both are returned.
* `fit_resistance`: least squares over the whole measured history, every
  section at once, by differentiating the ground-test simulation (Levenberg-Marquardt
  with forward-mode derivatives through diffrax), with standard errors from the
  Jacobian.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._engine.result import DeploymentResult
from .._engine.simulate import simulate, simulate_case
from .._model.case import Case
from .._model.dynamics import GroundTestDynamics, ground_test_forces, segment_at
from .._runtime.store import XLA_DEFAULTS, stored_jit

GROUND_TEST = GroundTestDynamics()


def check_ground_test_case(case: Case) -> None:
    """Raise ``ValueError`` unless ``case`` can be run as a ground test (a mortar or
    a rocket ejects the pack; a drogue needs an airflow the test does not have)."""
    refusal = case.system.ground_test_refusal
    if refusal is not None:
        raise ValueError(f"deployment.system: {refusal}")


def simulate_ground_test(case: Case, *, sample_times=None) -> DeploymentResult:
    """Simulate the vertical ground test of appendix C (eq. C1) for ``case``.

    The case describes the test: its atmosphere (at ``flight.altitude``) and
    ``planet.gravity`` are the test site's, its ``[mortar]`` or ``[rocket]`` table the
    ejection; the vehicle is held fixed (``[vehicle]`` and ``flight.velocity`` are not
    used). Returns the same [`DeploymentResult`][deployjax.DeploymentResult] as a flight
    simulation.
    """
    check_ground_test_case(case)
    return simulate(case, dynamics=GROUND_TEST, sample_times=sample_times)


# --------------------------------------------------------------------------------------
# Eq. (C2): the resistance from the measured motion.
# --------------------------------------------------------------------------------------


def local_derivatives(time, values, *, window: int = 25, degree: int = 3):
    """Smoothed value, first and second derivative of sampled data by local
    polynomial least squares (a Savitzky-Golay filter for any sampling).

    Each point gets a polynomial of ``degree`` fitted to the ``window`` points
    centred on it (shifted inward at the ends). NumPy; returns three arrays.
    """
    time = np.asarray(time, dtype=float)
    values = np.asarray(values, dtype=float)
    n = len(time)
    window = min(window, n)
    half = window // 2
    starts = np.clip(np.arange(n) - half, 0, n - window)
    index = starts[:, None] + np.arange(window)[None, :]
    dt = time[index] - time[:, None]
    scale = max(float(np.median(np.abs(np.diff(time)))) * half, 1e-12)
    powers = (dt / scale)[:, :, None] ** np.arange(degree + 1)[None, None, :]
    normal = np.einsum("nwi,nwj->nij", powers, powers)
    rhs = np.einsum("nwi,nw->ni", powers, values[index])
    coefficients = np.linalg.solve(normal, rhs[..., None])[..., 0]
    return (
        coefficients[:, 0],
        coefficients[:, 1] / scale,
        2.0 * coefficients[:, 2] / scale**2,
    )


def resistance_from_motion(case: Case, time, x, *, window: int = 25):
    """Unfurling resistance F_re at each measured point, eq. (C2) (N).

    ``F_re = F_T - m_e (xddot + g) - rho xdot^2 / 2 [(C_D A)_b + (C_D A)_r]``, with
    xdot and xddot from [`local_derivatives`][deployjax.local_derivatives] of the
    measured x(t). Every other term is the engine's own, eq. (C1) inverted: at each
    point [`ground_test_forces`][deployjax.ground_test_forces] gives m_e (eq. A5),
    F_T, the drag and the model's F_re and xddot at the measured (x, xdot), and
    ``F_re = F_re,model + m_e (xddot_model - xddot)`` (the two forms are equal
    algebraically; this one cannot drift from the simulated test).

    Returns ``(rate, resistance)`` as NumPy arrays.
    """
    check_ground_test_case(case)
    time = np.asarray(time, dtype=float)
    smooth_x, rate, acceleration = local_derivatives(time, x, window=window)
    resistance = _inverse_c1(
        case,
        jnp.asarray(time),
        jnp.asarray(smooth_x),
        jnp.asarray(rate),
        jnp.asarray(acceleration),
    )
    return rate, np.asarray(resistance)


@eqx.filter_jit
def _inverse_c1(case: Case, time, x, rate, acceleration):
    """Eq. (C2) at each point from the engine's eq. (C1) forces."""
    parachute = case.parachute
    total_length = jnp.sum(parachute.lengths)
    ends = jnp.cumsum(parachute.lengths)
    last = len(parachute.sections) - 1
    system = case.system

    def one(t, position, speed, measured):
        position = jnp.clip(position, 0.0, total_length)  # the masses of eq. (A5)
        section = jnp.minimum(jnp.searchsorted(ends, position, side="right"), last)
        burning = False if system.burnout_time is None else t < system.burnout_time
        state = jnp.stack([position, speed, 0.0, case.flight.altitude])
        forces = ground_test_forces(t, state, case, segment_at(case, section, burning))
        return forces.resistance + forces.exit_mass * (
            forces.deployment_acceleration - measured
        )

    return jax.vmap(one)(time, x, rate, acceleration)


# --------------------------------------------------------------------------------------
# Eqs. (C4)-(C5): the two-point solution.
# --------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class TwoPointRoot:
    """One root of the two-point solution.

    Attributes:
        pressure_parameter: K (s/m).
        friction: F_fr (N), eq. (C5).
        physical: K >= 0 and F_fr >= 0, both real.
    """

    pressure_parameter: float
    friction: float
    physical: bool


@dataclasses.dataclass(frozen=True)
class TwoPointSolution:
    """Both roots of eq. (C4) with their F_fr from eq. (C5).

    The quadratic is ``K^2 + 2 B K + 1 / (xdot_1 xdot_2) = 0``: the product of its
    roots is ``1 / (xdot_1 xdot_2)``, so one root has ``K sqrt(xdot_1 xdot_2) < 1``
    (the pressure force ``p A_b K xdot / (1 + K xdot)`` still grows almost linearly
    with the rate) and the other ``> 1`` (it is close to saturating at ``p A_b``).
    Both reproduce the two resistances exactly; a third point, or the physical
    bounds, decide.

    Attributes:
        report_root: ``K = -B - sqrt(B^2 - 1/(xdot_1 xdot_2))``, the root printed in
            eq. (C4): the smaller K.
        other_root: ``K = -B + sqrt(...)``: the larger K.
        real: whether the roots are real (``B^2 >= 1/(xdot_1 xdot_2)``); when they are
            not, no K fits both points and both roots hold NaN.
    """

    report_root: TwoPointRoot
    other_root: TwoPointRoot
    real: bool

    def residual(
        self, root: TwoPointRoot, rate, resistance, ambient_pressure, bag_area
    ):
        """Misfit ``F_re(measured) - F_re(eq. 8)`` of a root at a third point (N)."""
        k_rate = root.pressure_parameter * rate
        model = root.friction + ambient_pressure * bag_area * k_rate / (1.0 + k_rate)
        return resistance - model


def two_point_solution(
    rate_1: float,
    rate_2: float,
    resistance_1: float,
    resistance_2: float,
    ambient_pressure: float,
    bag_area: float,
) -> TwoPointSolution:
    """F_fr and K of one interval from the resistance at two points, eqs. (C4)-(C5).

    Args:
        rate_1: deployment rate xdot at the first point (m/s).
        rate_2: deployment rate xdot at the second point (m/s), different from
            ``rate_1``.
        resistance_1: F_re at the first point (N), e.g. from eq. (C2).
        resistance_2: F_re at the second point (N), different from
            ``resistance_1``.
        ambient_pressure: p_inf at the test (Pa).
        bag_area: A_b (m^2).
    """
    if rate_1 == rate_2 or resistance_1 == resistance_2:
        raise ValueError(
            "two_point_solution needs two points with different rates and different "
            "resistances"
        )
    pa = ambient_pressure * bag_area
    product = rate_1 * rate_2
    b = 0.5 * (
        (rate_1 + rate_2) - pa / (resistance_1 - resistance_2) * (rate_1 - rate_2)
    )
    b = b / product
    discriminant = b**2 - 1.0 / product
    real = discriminant >= 0.0
    root = np.sqrt(discriminant) if real else np.nan

    def make(k):
        if not np.isfinite(k):
            return TwoPointRoot(float("nan"), float("nan"), False)
        friction = resistance_1 - pa * k * rate_1 / (1.0 + k * rate_1)
        return TwoPointRoot(float(k), float(friction), bool(k >= 0 and friction >= 0))

    return TwoPointSolution(make(-b - root), make(-b + root), bool(real))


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
        converged: whether Levenberg-Marquardt met its tolerance.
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
        if not fit.converged:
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
            "points": self.points,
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


# Floors for the log-parametrisation of F_fr and K (a zero start cannot be scaled).
_FRICTION_FLOOR = 1e-3  # N
_PRESSURE_PARAMETER_FLOOR = 1e-7  # s/m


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
@stored_jit(name="deployjax.fit_solve", cpu_options=XLA_DEFAULTS)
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


@stored_jit(name="deployjax.fit_model", cpu_options=XLA_DEFAULTS)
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
    section parameters in ``case`` are the starting guesses. Levenberg-Marquardt
    (optimistix) on log F_fr and log K, with forward-mode derivatives through the ODE
    solve. Standard errors
    come from the Jacobian at the optimum: ``cov = s^2 (J^T J)^-1`` with ``s^2`` the
    residual variance. With rates, positions and rates are weighted by the inverse of
    their residual RMS from a first, positions-only fit.
    """
    check_ground_test_case(case)
    time = np.asarray(time, dtype=float)
    x = np.asarray(x, dtype=float)
    indices: Sequence[int] = covered_sections(case, float(np.max(x)))
    n = len(indices)
    names = [case.parachute.sections[i].name for i in indices]
    data = _Data(
        time=jnp.asarray(time),
        x=jnp.asarray(x),
        rate=None if rate is None else jnp.asarray(rate, dtype=float),
    )
    indices = tuple(indices)
    floors = jnp.asarray([_FRICTION_FLOOR] * n + [_PRESSURE_PARAMETER_FLOOR] * n)
    import optimistix as optx

    solver: optx.LevenbergMarquardt = optx.LevenbergMarquardt(rtol=rtol, atol=atol)

    start_physical = jnp.concatenate(
        [
            jnp.stack([case.parachute.sections[i].friction for i in indices]),
            jnp.stack([case.parachute.sections[i].pressure_parameter for i in indices]),
        ]
    )
    start = jnp.log(jnp.maximum(start_physical, floors))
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
    r, jac = np.asarray(residuals), np.asarray(jacobian)
    dof = max(len(r) - 2 * n, 1)
    variance = float(r @ r) / dof
    # Scale the columns first: F_fr (~10 N) and K (~1e-4 s/m) differ by orders of
    # magnitude, and an unscaled J^T J is too ill-conditioned to invert accurately.
    scale = np.abs(np.asarray(physical))
    scaled = jac * scale[None, :]
    covariance = variance * np.linalg.inv(scaled.T @ scaled) * np.outer(scale, scale)
    std = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    physical = np.asarray(physical)
    model_x, model_rate = np.asarray(model_x), np.asarray(model_rate)
    sections = tuple(
        FittedSection(
            name=names[j],
            index=indices[j],
            friction=float(physical[j]),
            friction_std=float(std[j]),
            pressure_parameter=float(physical[n + j]),
            pressure_parameter_std=float(std[n + j]),
        )
        for j in range(n)
    )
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
        converged=bool(result == optx.RESULTS.successful),
        iterations=int(steps),
    )
