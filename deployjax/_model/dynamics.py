"""The bag-vehicle equations of motion, eqs. (1)-(2), and line tension, eqs. (4), (6).

The state is ``(x, rate, vehicle_velocity, altitude)``: deployed distance x (m),
deployment rate xdot (m/s), vehicle speed v_v (m/s) and altitude h (m). Inside one
integration segment the section being unfurled (and so m', F_fr and K) and the
rocket's thrust are constant; a `Segment` holds those piecewise-constant
values so that every right-hand side the solver sees is smooth.
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp

from .._types import (
    Array,
    BoolScalar,
    Float,
    FloatScalar,
    FloatScalarLike,
    IntScalar,
    State,
)
from .case import Case
from .parachute import Parachute
from .resistance import unfurling_resistance
from .snatch import Hold


class Segment(eqx.Module):
    """Quantities that are constant over one integration segment.

    Attributes:
        section_index: index of the section at the bag mouth.
        start, end: deployed distance at which this section starts and ends (m).
        linear_density: m' of this section (kg/m).
        mass_before: mass of all sections before this one (kg).
        friction: F_fr of this section (N).
        pressure_parameter: K of this section (s/m).
        burning: whether the rocket (if any) is thrusting.
        held: with elastic lines (a ``[snatch]`` table), whether the pay-out is
            held at line stretch (the canopy in the bag): the lines are then the
            spring of ``hold`` (`deployjax._model.snatch`); None without elastic lines.
        hold: the spring of a hold at line stretch (`Hold`); None likewise.
    """

    section_index: IntScalar
    start: FloatScalar
    end: FloatScalar
    linear_density: FloatScalar
    mass_before: FloatScalar
    friction: FloatScalar
    pressure_parameter: FloatScalar
    burning: BoolScalar
    held: BoolScalar | None = None
    hold: Hold | None = None


def segment_at(
    case: Case,
    section_index: int | IntScalar,
    burning: bool | BoolScalar,
    held: BoolScalar | None = None,
    hold: Hold | None = None,
) -> Segment:
    """The [`Segment`][deployjax.Segment] for section ``section_index`` (a traced
    integer is fine), held at line stretch by the spring ``hold`` where ``held``
    (elastic lines only)."""
    parachute = case.parachute
    lengths = parachute.lengths
    masses = parachute.masses
    ends = jnp.cumsum(lengths)
    return Segment(
        section_index=jnp.asarray(section_index),
        start=(ends - lengths)[section_index],
        end=ends[section_index],
        linear_density=(masses / lengths)[section_index],
        mass_before=(jnp.cumsum(masses) - masses)[section_index],
        friction=parachute.frictions[section_index],
        pressure_parameter=parachute.pressure_parameters[section_index],
        burning=jnp.asarray(burning),
        held=None if held is None else jnp.asarray(held),
        hold=hold,
    )


class Forces(eqx.Module):
    """Every intermediate quantity of eqs. (1), (2), (4) and (8) at one instant.

    Attributes:
        unfurled_mass: m_u, mass of the unfurled parachute (kg).
        exit_mass: m_e = m_f + m_b + m_(d or r), eq. (A5) (kg).
        dynamic_pressure: q_inf = rho v^2 / 2 (Pa), eq. (A8).
        ambient_pressure: p_inf (Pa).
        resistance: F_re, eq. (8) (N).
        deployment_acceleration: xddot, eq. (1) (m/s^2).
        vehicle_acceleration: dv_v/dt, eq. (2) (m/s^2).
        climb_rate: dh/dt = v sin(gamma) (m/s).
        line_tension: T_V, tension at the vehicle attachment point, eq. (4) (N).
        bag_tension: T_b, the line tension at the bag: ``m' xdot^2 + F_re`` at the
            bag mouth (eq. A3) while the pack pays out, the stretched lines'
            tension while it is held (`deployjax._model.snatch`) (N).
    """

    unfurled_mass: FloatScalar
    exit_mass: FloatScalar
    dynamic_pressure: FloatScalar
    ambient_pressure: FloatScalar
    resistance: FloatScalar
    deployment_acceleration: FloatScalar
    vehicle_acceleration: FloatScalar
    climb_rate: FloatScalar
    line_tension: FloatScalar
    bag_tension: FloatScalar


def _pack_terms(time, state, case: Case, segment: Segment):
    """Unfurled mass m_u, m_e (eq. A5), ambient pressure and F_re (eq. 8): the terms
    the flight and the ground-test equations share."""
    x, rate, altitude = state[0], state[1], state[3]
    unfurled_mass = segment.mass_before + segment.linear_density * (x - segment.start)
    furled_mass = case.parachute.total_mass - unfurled_mass
    exit_mass = furled_mass + case.bag.mass + case.system.extractor_mass(time)
    ambient_pressure = case.atmosphere.pressure_at(altitude)
    resistance = unfurling_resistance(
        rate,
        ambient_pressure,
        case.bag.area,
        segment.friction,
        segment.pressure_parameter,
    )
    return unfurled_mass, exit_mass, ambient_pressure, resistance


def mouth_tension(
    time: FloatScalarLike, state: State, case: Case, segment: Segment
) -> FloatScalar:
    """The tension just outside the bag mouth, ``m' xdot^2 + F_re`` (eq. A3) (N)."""
    resistance = _pack_terms(time, state, case, segment)[3]
    return segment.linear_density * state[1] ** 2 + resistance


def deployment_forces(
    time: FloatScalarLike, state: State, case: Case, segment: Segment
) -> Forces:
    """Evaluate eqs. (1), (2), (4) and (8) at ``time`` and ``state`` (the pay-out;
    a segment held at line stretch has the hold's equations instead,
    `snatch_forces`)."""
    rate, velocity, altitude = state[1], state[2], state[3]
    system = case.system
    bag = case.bag
    sin_gamma = case.flight.sin_flight_path_angle
    gravity = case.planet.gravity

    unfurled_mass, exit_mass, ambient_pressure, resistance = _pack_terms(
        time, state, case, segment
    )
    carried_mass = case.vehicle.mass + unfurled_mass
    dynamic_pressure = 0.5 * case.atmosphere.density_at(altitude) * velocity**2
    pickup = segment.linear_density * rate**2  # m' xdot^2, momentum of unfurling
    vehicle_drag = case.vehicle.drag_area * dynamic_pressure

    # Eq. (1).
    pull = system.extraction_force(dynamic_pressure, segment.burning)
    pull = pull + bag.wake_factor * bag.drag_area * dynamic_pressure
    deployment_acceleration = pull / exit_mass - (
        vehicle_drag / carried_mass
        + pickup / carried_mass
        + (1.0 / carried_mass + 1.0 / exit_mass) * resistance
    )
    # Eq. (2).
    vehicle_acceleration = -(
        (vehicle_drag + pickup + resistance) / carried_mass + gravity * sin_gamma
    )
    # Eq. (4).
    line_tension = (
        pickup
        + resistance
        + unfurled_mass * (vehicle_acceleration + gravity * sin_gamma)
    )
    return Forces(
        unfurled_mass=unfurled_mass,
        exit_mass=exit_mass,
        dynamic_pressure=dynamic_pressure,
        ambient_pressure=ambient_pressure,
        resistance=resistance,
        deployment_acceleration=deployment_acceleration,
        vehicle_acceleration=vehicle_acceleration,
        climb_rate=velocity * sin_gamma,
        line_tension=line_tension,
        bag_tension=pickup + resistance,
    )


def ground_test_forces(
    time: FloatScalarLike, state: State, case: Case, segment: Segment
) -> Forces:
    """The vertical ground test of appendix C, eq. (C1).

    The vehicle is held fixed (v_v = 0) and the bag is shot straight up against
    gravity. Drag comes from the bag's own speed through still air and opposes it:
    ``xddot = F_T / m_e - {g + [F_re + rho xdot^2 / 2 ((C_D A)_b + (C_D A)_r)] / m_e}``.
    The tension at the vehicle is eq. (4) with dv_v/dt = 0 and gamma = 90 deg:
    ``T_V = m' xdot^2 + F_re + m_u g``. The atmosphere is evaluated at
    ``flight.altitude`` (the test site) and ``planet.gravity`` is the site's gravity.
    """
    rate, altitude = state[1], state[3]
    system = case.system
    bag = case.bag
    gravity = case.planet.gravity

    unfurled_mass, exit_mass, ambient_pressure, resistance = _pack_terms(
        time, state, case, segment
    )
    bag_dynamic_pressure = 0.5 * case.atmosphere.density_at(altitude) * rate**2
    thrust = system.extraction_force(0.0, segment.burning)  # F_T alone (q = 0)
    extractor_drag_area = system.extractor_drag_area()
    drag = bag_dynamic_pressure * (bag.drag_area + extractor_drag_area)
    deployment_acceleration = thrust / exit_mass - (
        gravity + (resistance + drag) / exit_mass
    )
    pickup = segment.linear_density * rate**2
    zero = jnp.zeros_like(rate)
    return Forces(
        unfurled_mass=unfurled_mass,
        exit_mass=exit_mass,
        dynamic_pressure=bag_dynamic_pressure,
        ambient_pressure=ambient_pressure,
        resistance=resistance,
        deployment_acceleration=deployment_acceleration,
        vehicle_acceleration=zero,
        climb_rate=zero,
        line_tension=pickup + resistance + unfurled_mass * gravity,
        bag_tension=pickup + resistance,
    )


class AbstractDynamics(eqx.Module):
    """Which equations of motion a simulation integrates."""

    @abc.abstractmethod
    def forces(
        self, time: FloatScalarLike, state: State, case: Case, segment: Segment
    ) -> Forces:
        """Every intermediate quantity at ``time`` and ``state``."""


class FlightDynamics(AbstractDynamics):
    """Deployment in flight: eqs. (1), (2) and (4)
    ([`deployment_forces`][deployjax.deployment_forces])."""

    def forces(self, time, state, case, segment) -> Forces:
        return deployment_forces(time, state, case, segment)


class GroundTestDynamics(AbstractDynamics):
    """The vertical ground test: eq. (C1)
    ([`ground_test_forces`][deployjax.ground_test_forces])."""

    def forces(self, time, state, case, segment) -> Forces:
        return ground_test_forces(time, state, case, segment)


def vector_field(time: FloatScalarLike, state: State, args) -> State:
    """d(state)/dt for diffrax: ``args = (case, segment, dynamics)``."""
    case, segment, dynamics = args
    forces = dynamics.forces(time, state, case, segment)
    return jnp.stack(
        [
            state[1],
            forces.deployment_acceleration,
            forces.vehicle_acceleration,
            forces.climb_rate,
        ]
    )


def tension_and_rate(
    time: FloatScalarLike,
    state: State,
    case: Case,
    segment: Segment,
    dynamics: AbstractDynamics | None = None,
) -> tuple[FloatScalar, FloatScalar]:
    """T_V (eq. 4) and its time derivative dT_V/dt along the trajectory (N, N/s)."""
    dynamics = FlightDynamics() if dynamics is None else dynamics

    def tension(y):
        return dynamics.forces(time, y, case, segment).line_tension

    rates = vector_field(time, state, (case, segment, dynamics))
    return jax.jvp(tension, (state,), (rates,))


def tension_curvature(
    time: FloatScalarLike,
    state: State,
    case: Case,
    segment: Segment,
    dynamics: AbstractDynamics | None = None,
) -> tuple[FloatScalar, FloatScalar, FloatScalar]:
    """T_V, dT_V/dt and d^2T_V/dt^2 along the trajectory (N, N/s, N/s^2).

    d^2T_V/dt^2 is the central difference of dT_V/dt over ``t +- h`` along the
    straight line through the state in the direction of its rates (the trajectory to
    second order in h), with ``h = 1e-6 (1 + |t|)`` s: the error is of relative order
    ``(h / tau)^2`` for a tension that changes on a time scale ``tau``, plus a
    rounding error of order ``1e-15 tau / h``: 1e-14 to 4e-10 of the exact nested
    derivative on the default case's three systems (tests/test_simulate.py). In the
    polish of a minimum, ``T - T'^2 / (2 T'')``, that error is multiplied by the
    square of the small T': against the nested derivative, an interior minimum moved
    by 3e-16 and its derivatives by 5e-15 (relative). The three points are evaluated
    as one batch: in a compiled program it takes about a third of the operations of
    the exact nested derivative.
    """
    dynamics = FlightDynamics() if dynamics is None else dynamics
    time = jnp.asarray(time, dtype=float)
    rates = vector_field(time, state, (case, segment, dynamics))
    # A step that is exact in floating point, (t + h) - t, so that the times and the
    # states move by the same h.
    step = (time + 1e-6 * (1.0 + jnp.abs(time))) - time
    times = jnp.stack([time, time + step, time - step])
    states = jnp.stack([state, state + step * rates, state - step * rates])
    tensions, slopes = jax.vmap(
        lambda t, y: tension_and_rate(t, y, case, segment, dynamics)
    )(times, states)
    return tensions[0], slopes[0], (slopes[1] - slopes[2]) / (2.0 * step)


def unfurled_mass_to(parachute: Parachute, distance: Float[Array, "..."]) -> Array:
    """Mass of the parachute between the vehicle and ``distance`` along it (kg).

    This is Delta m of eq. (5)-(6) for a point at ``distance`` (m) from the vehicle
    attachment point, and m_u(x) for ``distance = x``.
    """
    lengths = parachute.lengths
    starts = jnp.cumsum(lengths) - lengths
    distance = jnp.asarray(distance)[..., None]
    fraction = jnp.clip((distance - starts) / lengths, 0.0, 1.0)
    return jnp.sum(fraction * parachute.masses, axis=-1)


def tension_profile(
    state: State,
    case: Case,
    segment: Segment,
    distance: Float[Array, " points"],
    time: FloatScalarLike = 0.0,
) -> Float[Array, " points"]:
    """Line tension along the unfurled parachute, eq. (6) (N).

    ``T = m' xdot^2 + F_re + (m_u - Delta m)(dv_v/dt + g sin gamma)`` at points
    ``distance`` (m, 0 <= distance <= x) from the vehicle: T_V at the vehicle
    (distance 0, eq. 4), falling to ``m' xdot^2 + F_re`` (eq. A3, the tension at the
    bag mouth) at distance x.
    """
    forces = deployment_forces(time, state, case, segment)
    gravity_term = case.planet.gravity * case.flight.sin_flight_path_angle
    delta_mass = unfurled_mass_to(case.parachute, distance)
    mouth = segment.linear_density * state[1] ** 2 + forces.resistance
    return mouth + (forces.unfurled_mass - delta_mass) * (
        forces.vehicle_acceleration + gravity_term
    )
