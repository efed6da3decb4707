"""The vertical ground test of appendix C: simulate it, and identify the bag's
unfurling resistance (F_fr and K of eq. 8) from a measured motion x(t).

Three ways to get F_fr and K out of a test, from the report's to the modern one:

* `resistance_from_motion`, eq. (C2): the resistance at every measured point,
  from x(t) differentiated numerically.
* `two_point_solution`, eqs. (C4)-(C5): F_fr and K of one interval from the
  resistance at two points. The quadratic behind (C4) has two roots that both fit the
  two points exactly; both are returned.
* `fit_resistance` (`deployjax._studies.fit`): least squares over the whole measured history, every
  section at once, by differentiating the ground-test simulation (Levenberg-Marquardt
  with forward-mode derivatives through diffrax), with standard errors from the
  Jacobian."""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._engine.result import DeploymentResult
from .._engine.simulate import simulate
from .._model.case import Case
from .._model.dynamics import GroundTestDynamics, ground_test_forces, segment_at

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
    measured x(t), over ``window`` points (default 25). Every other term is the engine's own, eq. (C1) inverted: at each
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
