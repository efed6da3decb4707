"""Elastic suspension lines: the snatch at line stretch and at full stretch.

Beyond the report. TN D-5619's lines are inextensible. With a ``[snatch]`` table the
deployed part of the parachute is an elastic member of axial stiffness EA between
the vehicle and the bag: a massless spring whose length is the deployed length
``l = min(x_d, l_e)`` (l_e, ``snatch.elastic_length``, defaults to the parachute's
total length: the part within l_e of the vehicle stretches, the rest is stiff). Its
mass is carried with the vehicle, as the report carries the unfurled parachute.

**While the pack pays out** the line tension at the bag is the report's mouth
tension ``T_b = m' xdot^2 + F_re`` (eq. A3) and the lines' elongation is
``e = T_b l / EA``. The elongation changes by pay-out, which acts as a dashpot in
series with the spring: it relaxes on the time scale ``tau = (dT_b/dxdot) / k``
(``k = EA / l``), milliseconds on the built-in cases, against tenths of a second
for the deployment. deployjax takes that relaxation as instantaneous (quasi-static pay-out):
the bag moves with the pay-out, eqs. (1)-(2) as in the report, and the elongation
(mm to cm) is left out of the kinematics. ``docs/model.md`` compares this with the
relaxation resolved (``tests/test_snatch.py`` integrates it with scipy's Radau).

**Where the pay-out is held** the lines are a spring between two masses:

* at **line stretch** (x reaches the last section, the canopy), when the canopy is
  held in the bag by ties or locking stows until the tension at the bag reaches
  ``bag.canopy_release_load`` R: the deployed length stays x_d = the lines'
  length; the arrested mass is the bag with the canopy still in it (and the
  extractor), ``m_a = m_f - m_u(x_d) + m_b + m_(d or r)``;
* after **full stretch** (x_d = L): ``m_a = m_b`` (if the bag stays attached to the
  canopy apex) ``+ m_(d or r)``; a free bag behind a mortar leaves nothing.

With m_c = m_v + m_u(x_d), the state's x the bag's distance from the vehicle, and
the spring slack at ``x_s`` (the tension is continuous when the hold begins:
``x_s = x - (T_b - c xdot) / k``, `starting_hold`)::

    k = EA / min(x_d, l_e),   c = 2 zeta sqrt(k m_eff),   m_eff = m_c m_a / (m_c + m_a)
    T = max(k (x - x_s) + c xdot, 0)                 (the lines' tension, N)
    xddot = P / m_a - D_v / m_c - (1/m_c + 1/m_a) T
    dv_v/dt = -(D_v + T) / m_c - g sin(gamma)
    T_V = T + m_u(x_d) (dv_v/dt + g sin(gamma))      (eq. 4's form, at the vehicle)

eqs. (1)-(2) with F_re replaced by T and no bag strip (m' = 0): P is the extractor's
pull (drogue drag, rocket thrust while it burns, and drag) plus the bag's drag when
the bag is there. Without damping and aerodynamics the first tension peak is
``sqrt(T_0^2 + k m_eff u^2)`` for a hold that starts at T_0 with the bag moving away
at u (``u sqrt(k m_eff)`` from slack).

**Release** (T = R): the canopy pays out as the report models. The stored
elongation ``(R - T_b) / k`` is paid out at once (the same quasi-static limit), so
the deployed length jumps to the bag's distance; the canopy cloth paid out,
``dm = m' (x - x_d)``, joins the vehicle side with momentum conserved (an inelastic
pick-up): ``v_v -> v_v - dm xdot / (m_c + dm)``, ``xdot -> xdot m_c / (m_c + dm)``.
A canopy whose tension peaks below R is never released: the run ends at the peak
with status ``canopy_retained``. (A hold at line stretch whose tension would not
rise, the bag all but stopped, is not begun: the canopy pays out at once.)
"""

import equinox as eqx
import jax
import jax.numpy as jnp

from .._types import Array, BoolScalar, FloatScalar, FloatScalarLike, State
from .leaf import as_leaf, as_optional_leaf


class Snatch(eqx.Module):
    """The suspension lines as an elastic member (the ``[snatch]`` table).

    Attributes:
        stiffness: EA, the suspension lines' combined axial stiffness: force per unit
            strain (N).
        elastic_length: l_e, the length that stretches, from the vehicle (m);
            ``None``: the parachute's total length. The spring's length is the
            deployed length up to l_e.
        damping_ratio: zeta, viscous damping as a fraction of critical for the
            two-mass system of a hold (0: none).
    """

    stiffness: FloatScalar = eqx.field(converter=as_leaf)
    elastic_length: FloatScalar | None = eqx.field(
        converter=as_optional_leaf, default=None
    )
    damping_ratio: FloatScalar = eqx.field(converter=as_leaf, default=0.0)


class Hold(eqx.Module):
    """Where the pay-out is held and the lines act as a spring.

    Attributes:
        deployed_length: x_d, the length out of the bag (m): the lines' length at
            line stretch, the total length after full stretch.
        slack_point: x_s, the bag's distance from the vehicle at which the spring
            is slack (m).
        bag_on: whether the bag is part of the arrested mass (always at line
            stretch; after full stretch if it stays attached to the apex).
    """

    deployed_length: FloatScalar
    slack_point: FloatScalar
    bag_on: BoolScalar


class SnatchForces(eqx.Module):
    """Every intermediate quantity of a hold at one instant (module docstring).

    Attributes:
        arrested_mass: m_a, the mass on the bag's side (kg).
        carried_mass: m_c = m_v + m_u(x_d), vehicle plus deployed lines (kg).
        spring_rate: k = EA / min(x_d, l_e) (N/m).
        damping: c = 2 zeta sqrt(k m_eff) (N s/m).
        elongation: e = x - x_s (m).
        strain: e / min(x_d, l_e).
        tension: T = max(k e + c xdot, 0), the stretched lines' tension (N).
        deployment_acceleration: xddot (m/s^2).
        vehicle_acceleration: dv_v/dt (m/s^2).
        climb_rate: dh/dt (m/s).
        line_tension: T_V, the tension at the vehicle attachment (N).
    """

    arrested_mass: FloatScalar
    carried_mass: FloatScalar
    spring_rate: FloatScalar
    damping: FloatScalar
    elongation: FloatScalar
    strain: FloatScalar
    tension: FloatScalar
    deployment_acceleration: FloatScalar
    vehicle_acceleration: FloatScalar
    climb_rate: FloatScalar
    line_tension: FloatScalar


def elastic_length(case) -> FloatScalar:
    """l_e (m): ``snatch.elastic_length``, or the parachute's total length."""
    length = case.snatch.elastic_length
    return case.parachute.total_length if length is None else length


def spring_length(case, deployed_length: FloatScalarLike) -> FloatScalar:
    """The spring's length ``min(x_d, l_e)`` for a deployed length x_d (m)."""
    return jnp.minimum(deployed_length, elastic_length(case))


def spring_rate(case, deployed_length: FloatScalarLike) -> FloatScalar:
    """k = EA / min(x_d, l_e) (N/m)."""
    return case.snatch.stiffness / spring_length(case, deployed_length)


def release_load(case) -> FloatScalar:
    """R, ``bag.canopy_release_load`` (N; 0 when left out: the canopy pays out as
    soon as the lines are out, the report's progressive pay-out)."""
    load = case.bag.canopy_release_load
    return jnp.zeros_like(case.bag.mass) if load is None else load


def _unfurled_mass(case, deployed_length):
    from .dynamics import unfurled_mass_to

    return unfurled_mass_to(case.parachute, deployed_length)


def arrested_mass(case, time: FloatScalarLike, hold: Hold) -> FloatScalar:
    """m_a (kg): the parachute still in the bag, the bag if it is there, and the
    extractor at ``time``."""
    furled = case.parachute.total_mass - _unfurled_mass(case, hold.deployed_length)
    bag = jnp.where(hold.bag_on, case.bag.mass, 0.0)
    return furled + bag + case.system.extractor_mass(time)


def snatch_forces(
    time: FloatScalarLike, state: State, case, burning: Array, hold: Hold
) -> SnatchForces:
    """A hold's equations (module docstring) at ``time`` and ``state`` (the
    deployment's state ``(x, rate, vehicle_velocity, altitude)``, x the bag's
    distance from the vehicle). A zero arrested mass is replaced by 1 kg in the
    divisions (such a hold is not run)."""
    x, rate, velocity, altitude = state[0], state[1], state[2], state[3]
    bag = case.bag
    gravity = case.planet.gravity
    sin_gamma = case.flight.sin_flight_path_angle
    length = spring_length(case, hold.deployed_length)
    mass = arrested_mass(case, time, hold)
    mass = jnp.where(mass > 0, mass, 1.0)
    deployed_mass = _unfurled_mass(case, hold.deployed_length)
    carried = case.vehicle.mass + deployed_mass
    reduced = carried * mass / (carried + mass)
    rate_of_spring = case.snatch.stiffness / length
    damping = 2.0 * case.snatch.damping_ratio * jnp.sqrt(rate_of_spring * reduced)
    elongation = x - hold.slack_point
    tension = jnp.maximum(rate_of_spring * elongation + damping * rate, 0.0)
    dynamic_pressure = 0.5 * case.atmosphere.density_at(altitude) * velocity**2
    pull = case.system.extraction_force(dynamic_pressure, burning)
    bag_drag = bag.wake_factor * bag.drag_area * dynamic_pressure
    pull = pull + jnp.where(hold.bag_on, bag_drag, 0.0)
    vehicle_drag = case.vehicle.drag_area * dynamic_pressure
    vehicle_acceleration = -(vehicle_drag + tension) / carried - gravity * sin_gamma
    return SnatchForces(
        arrested_mass=mass,
        carried_mass=carried,
        spring_rate=rate_of_spring,
        damping=damping,
        elongation=elongation,
        strain=elongation / length,
        tension=tension,
        deployment_acceleration=pull / mass
        - vehicle_drag / carried
        - (1.0 / carried + 1.0 / mass) * tension,
        vehicle_acceleration=vehicle_acceleration,
        climb_rate=velocity * sin_gamma,
        line_tension=tension
        + deployed_mass * (vehicle_acceleration + gravity * sin_gamma),
    )


def snatch_vector_field(time, state, args):
    """d(state)/dt in a hold, for diffrax: ``args = (case, burning, hold)``."""
    case, burning, hold = args
    forces = snatch_forces(time, state, case, burning, hold)
    return jnp.stack(
        [
            state[1],
            forces.deployment_acceleration,
            forces.vehicle_acceleration,
            forces.climb_rate,
        ]
    )


def tension_rate(time, state, case, burning, hold: Hold) -> FloatScalar:
    """dT/dt along a hold's trajectory while the lines are taut (N/s):
    ``k xdot + c xddot``, plus ``(dc/dt) xdot`` while a rocket's mass falls
    (forward mode through `snatch_forces`)."""

    def tension(t, y):
        # k e + c edot before the clamp at zero: where a hold starts from slack e
        # is zero to rounding, either side, and the clamp's derivative says nothing.
        forces = snatch_forces(t, y, case, burning, hold)
        return forces.spring_rate * forces.elongation + forces.damping * y[1]

    time = jnp.asarray(time, dtype=float)
    rates = snatch_vector_field(time, state, (case, burning, hold))
    return jax.jvp(tension, (time, state), (jnp.ones_like(time), rates))[1]


def starting_hold(
    case,
    time: FloatScalarLike,
    state: State,
    burning: Array,
    deployed_length: FloatScalarLike,
    bag_on: bool | BoolScalar,
    tension: FloatScalarLike,
) -> tuple[Hold, FloatScalar]:
    """The hold that begins at ``time`` and ``state`` with the lines carrying
    ``tension`` (the line tension at the bag the moment before), and dT/dt at its
    start. The tension is continuous: the spring is slack at
    ``x_s = x - (T - c xdot) / k``, so that the dashpot's ``c xdot`` does not jump
    in as the pay-out stops."""
    deployed_length = jnp.asarray(deployed_length, dtype=float)
    bag_on = jnp.asarray(bag_on)
    trial = Hold(deployed_length=deployed_length, slack_point=state[0], bag_on=bag_on)
    forces = snatch_forces(time, state, case, burning, trial)
    slack = state[0] - (tension - forces.damping * state[1]) / forces.spring_rate
    hold = Hold(deployed_length=deployed_length, slack_point=slack, bag_on=bag_on)
    return hold, tension_rate(time, state, case, burning, hold)


def picked_up(case, state: State, hold: Hold, cloth: FloatScalarLike) -> State:
    """The state just after a release: the canopy cloth paid out at once (mass
    ``cloth``, kg: ``m' (x - x_d)`` up to the canopy's mass) joins the vehicle side
    with momentum conserved (module docstring)."""
    carried = case.vehicle.mass + _unfurled_mass(case, hold.deployed_length)
    share = cloth / (carried + cloth)
    return jnp.stack(
        [state[0], state[1] * (1.0 - share), state[2] - share * state[1], state[3]]
    )
