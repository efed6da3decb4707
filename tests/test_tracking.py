"""The running minimum of the line tension inside the solver (the tracker of
``deployjax._engine.tracking``): the closed-form minimum of a step's cubic Hermite
interpolant against cubics with a known minimum (the interpolant of a cubic is the
cubic itself, so the answer is exact to rounding), and the tracking solver in a
diffrax solve against tensions whose minimum is known in closed form.

End-to-end tests cannot see an error in the cubic's minimum: the engine polishes
the minimum by Newton steps that start from it, and the default case's minimum is
at a step's end. These tests check it where it is computed."""

import math

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from deployjax.internal import close_tracker, interval_minimum, tracking_solver


def _cubic(scale, low_root, high_root, constant, shift=0.0):
    """p(t) = scale (u^3 - 3/2 (r1 + r2) u^2 + 3 r1 r2 u) + constant, u = t - shift:
    p'(t) = 3 scale (u - r1)(u - r2). Its local minimum is at the larger root for
    scale > 0 and at the smaller one for scale < 0. Returns (p, p', t_min)."""
    r1, r2 = low_root, high_root

    def value(t):
        u = t - shift
        return scale * (u**3 - 1.5 * (r1 + r2) * u**2 + 3.0 * r1 * r2 * u) + constant

    def slope(t):
        u = t - shift
        return 3.0 * scale * (u - r1) * (u - r2)

    return value, slope, shift + (r2 if scale > 0 else r1)


# (scale, roots, constant, shift, interval): each with the minimum inside the
# interval, the slope negative at its start and positive at its end.
CUBICS = {
    "rising cubic": (2.0, (-1.0, 0.7), 5.0, 0.0, (0.2, 1.5)),
    "falling cubic": (-1.5, (0.4, 3.0), -2.0, 0.0, (0.1, 1.2)),
    "late interval, short step": (0.5, (-10.0, 0.6), 40.0, 1000.0, (1000.55, 1000.62)),
    "minimum near the start": (1.0, (-2.0, 0.21), 1.0, 0.0, (0.2, 1.0)),
    "minimum near the end": (1.0, (-2.0, 0.99), 1.0, 0.0, (0.2, 1.0)),
    "negative times": (1.0, (-3.0, -0.6), 2.0, 0.0, (-1.0, -0.3)),
}


@pytest.mark.parametrize("name", list(CUBICS))
def test_interval_minimum_of_a_cubic_is_exact(name):
    scale, (r1, r2), constant, shift, (start, end) = CUBICS[name]
    value, slope, t_min = _cubic(scale, r1, r2, constant, shift)
    assert start < t_min < end and slope(start) < 0 < slope(end)
    found_value, found_time, found = interval_minimum(
        start, end, value(start), value(end), slope(start), slope(end)
    )
    assert bool(found)
    # Exact but for rounding: the interpolant of a cubic is the cubic.
    np.testing.assert_allclose(
        float(found_time), t_min, rtol=0, atol=1e-12 * (1 + abs(t_min))
    )
    np.testing.assert_allclose(float(found_value), value(t_min), rtol=1e-13, atol=1e-13)
    # The minimum lies below both ends (a test that read an end would fail).
    assert float(found_value) < min(value(start), value(end)) - 1e-6 * abs(scale)


def test_interval_minimum_of_a_quadratic():
    """The cubic coefficient is zero: the rationalised root still holds."""
    curvature, t_min, constant = 3.0, 0.35, -7.0
    value = lambda t: curvature * (t - t_min) ** 2 + constant  # noqa: E731
    slope = lambda t: 2.0 * curvature * (t - t_min)  # noqa: E731
    found_value, found_time, found = interval_minimum(
        0.0, 1.0, value(0.0), value(1.0), slope(0.0), slope(1.0)
    )
    assert bool(found)
    np.testing.assert_allclose(float(found_time), t_min, atol=1e-14)
    np.testing.assert_allclose(float(found_value), constant, rtol=1e-14)


def test_interval_minimum_elementwise():
    """Arrays of intervals at once give each its own minimum."""
    starts, ends, values0, values1, slopes0, slopes1, expected = (
        [],
        [],
        [],
        [],
        [],
        [],
        [],
    )
    for scale, (r1, r2), constant, shift, (start, end) in CUBICS.values():
        value, slope, t_min = _cubic(scale, r1, r2, constant, shift)
        starts.append(start)
        ends.append(end)
        values0.append(value(start))
        values1.append(value(end))
        slopes0.append(slope(start))
        slopes1.append(slope(end))
        expected.append((t_min, value(t_min)))
    found_value, found_time, found = interval_minimum(
        *map(jnp.asarray, (starts, ends, values0, values1, slopes0, slopes1))
    )
    assert np.all(found)
    np.testing.assert_allclose(found_time, [t for t, _ in expected], rtol=1e-12)
    np.testing.assert_allclose(
        found_value, [v for _, v in expected], rtol=1e-13, atol=1e-13
    )


@pytest.mark.parametrize(
    "start_slope, end_slope",
    [(1.0, 2.0), (-1.0, -2.0), (0.0, 2.0), (-1.0, 0.0), (2.0, -1.0)],
    ids=["rising", "falling", "flat start", "flat end", "a maximum"],
)
def test_no_interior_minimum_without_a_sign_change(start_slope, end_slope):
    """Only a slope going from negative to positive holds an interior minimum."""
    value, time, found = interval_minimum(0.0, 1.0, 1.0, 1.5, start_slope, end_slope)
    assert not bool(found)
    assert math.isinf(float(value)) and float(value) > 0


def test_no_interior_minimum_in_an_empty_interval():
    value, _, found = interval_minimum(2.0, 2.0, 1.0, 1.0, -1.0, 1.0)
    assert not bool(found) and math.isinf(float(value))


def test_gradient_of_the_minimum_is_the_envelope_derivative():
    """d(min)/d(constant) = 1 and d(min)/d(scale) = the cubic's shape at t_min
    without the constant (the envelope theorem), by differentiating the inputs."""
    scale, (r1, r2), constant, shift, (start, end) = CUBICS["rising cubic"]

    def minimum(scale, constant):
        value, slope, _ = _cubic(scale, r1, r2, constant, shift)
        return interval_minimum(
            start, end, value(start), value(end), slope(start), slope(end)
        )[0]

    d_scale, d_constant = jax.grad(minimum, argnums=(0, 1))(scale, constant)
    shape, _, t_min = _cubic(1.0, r1, r2, 0.0, shift)
    np.testing.assert_allclose(float(d_constant), 1.0, rtol=1e-12)
    np.testing.assert_allclose(float(d_scale), shape(t_min), rtol=1e-12)


def _track(tension, t1, step):
    """The tracked minimum of ``tension(t) -> (T, dT/dt)`` over [0, t1], solved with
    a constant step (the state does not move; T depends on time alone)."""
    adjoint = diffrax.RecursiveCheckpointAdjoint()
    solution = diffrax.diffeqsolve(
        diffrax.ODETerm(lambda t, y, args: jnp.zeros_like(y)),
        tracking_solver(adjoint, lambda t, y, args: tension(t)),
        t0=0.0,
        t1=t1,
        dt0=step,
        y0=jnp.zeros(4),
        stepsize_controller=diffrax.ConstantStepSize(),
        saveat=diffrax.SaveAt(t1=True, solver_state=True),
        adjoint=adjoint,
        max_steps=1000,
    )
    final_value, final_slope = tension(jnp.asarray(t1))
    return close_tracker(solution.solver_state, t1, final_value, final_slope)


def test_tracker_finds_a_minimum_inside_a_step():
    """A cubic tension whose minimum lies inside a step: exact to rounding."""
    value, slope, t_min = _cubic(2.0, -1.0, 0.7, 5.0)
    minimum = _track(lambda t: (value(t), slope(t)), t1=1.5, step=0.25)
    assert bool(minimum.interior)
    np.testing.assert_allclose(float(minimum.time), t_min, atol=1e-12)
    np.testing.assert_allclose(float(minimum.value), value(t_min), rtol=1e-13)
    # The step that holds it starts at 0.5 (steps of 0.25 from 0).
    np.testing.assert_allclose(float(minimum.step_time), 0.5, atol=1e-14)


def test_tracker_finds_a_minimum_in_the_last_step_closed_at_the_end():
    """The solve ends inside the step that holds the minimum (t1 off the grid of
    steps): the step is closed with the values at t1."""
    value, slope, t_min = _cubic(1.0, -2.0, 0.93, 0.0)
    minimum = _track(lambda t: (value(t), slope(t)), t1=1.1, step=0.4)
    assert bool(minimum.interior)
    np.testing.assert_allclose(float(minimum.time), t_min, atol=1e-12)
    np.testing.assert_allclose(float(minimum.value), value(t_min), rtol=1e-13)


def test_tracker_keeps_the_lowest_of_several_minima():
    """T = cos t - 0.05 t has local minima at pi + asin(0.05) and 3 pi + asin(0.05)
    (slope -sin t - 0.05 = 0, curvature -cos t > 0), the later one lower by 0.1 pi:
    the minimum over [0, 12] is the later one."""
    tension = lambda t: (jnp.cos(t) - 0.05 * t, -jnp.sin(t) - 0.05)  # noqa: E731
    minimum = _track(tension, t1=12.0, step=0.2)
    t_min = 3.0 * math.pi + math.asin(0.05)
    exact = math.cos(t_min) - 0.05 * t_min
    # Hermite interpolation of a smooth function: error of order h^4 |T''''| / 384.
    assert bool(minimum.interior)
    np.testing.assert_allclose(float(minimum.value), exact, atol=1e-5)
    np.testing.assert_allclose(float(minimum.time), t_min, atol=2e-3)
    # The earlier, higher minimum near pi would be 0.1 pi higher.
    assert (
        float(minimum.value)
        < math.cos(math.pi + math.asin(0.05)) - 0.05 * math.pi - 0.3
    )


def test_tracker_at_a_step_end_when_the_tension_only_falls():
    """A tension that falls throughout has its minimum at the end, not inside."""
    minimum = _track(lambda t: (10.0 - t**2, -2.0 * t), t1=2.0, step=0.3)
    assert not bool(minimum.interior)
    np.testing.assert_allclose(float(minimum.time), 2.0, atol=1e-14)
    np.testing.assert_allclose(float(minimum.value), 6.0, rtol=1e-14)


def test_tracker_at_the_start_when_the_tension_only_rises():
    minimum = _track(lambda t: (3.0 + t**2, 2.0 * t), t1=2.0, step=0.3)
    assert not bool(minimum.interior)
    assert float(minimum.time) == 0.0
    np.testing.assert_allclose(float(minimum.value), 3.0, rtol=1e-15)


def test_tracker_keeps_the_earliest_of_equal_minima():
    """A tension constant in time has its minimum everywhere: the tracker reports
    the earliest time (a later candidate must be strictly lower to replace it)."""
    minimum = _track(lambda t: (5.0 + 0.0 * t, 0.0 * t), t1=2.0, step=0.3)
    assert float(minimum.value) == 5.0
    assert float(minimum.time) == 0.0
    assert not bool(minimum.interior)


@pytest.mark.parametrize(
    "slopes",
    [(1.0, 2.0), (-1.0, -2.0), (-1.0, 2.0)],
    ids=["no sign change", "falling", "an interval too short"],
)
def test_gradients_are_finite_where_no_interior_minimum_is_found(slopes):
    """Where a step holds no interior minimum the answer is the constant inf, and
    its derivatives must be zero, not NaN: the masked arithmetic uses safe values
    first ("double where"), so a solve's gradient is not poisoned by its steps
    without a minimum (most of them)."""
    start_slope, end_slope = slopes
    end = 0.0 if slopes == (-1.0, 2.0) else 1.0  # an empty interval

    def outputs(*arguments):
        value, time, _ = interval_minimum(*arguments)
        return jnp.where(jnp.isfinite(value), value, 0.0) + time

    arguments = (0.0, end, 1.0, 1.5, start_slope, end_slope)
    assert not bool(interval_minimum(*arguments)[2])
    gradient = jax.grad(outputs, argnums=tuple(range(6)))(*arguments)
    assert all(float(g) == 0.0 for g in gradient), gradient
