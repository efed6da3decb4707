"""The sizing relations of TN D-5619's "Selection of parachute deployment systems".

Eq. (9), the minimum peak reaction load of a mortar; eq. (10) (= D6), the flight
ejection velocity predicted from a ground test; eqs. (D2)-(D5), the energy and
momentum balances eq. (10) is derived from, solved directly for the absolute
velocities of the pack and the vehicle; eq. (11), the weight of a drogue parachute;
eq. (12), the weight of an extractor rocket.

Every function is plain ``jax.numpy`` with no Python control flow on values: it works
under ``jit``, ``vmap`` and ``grad``, and broadcasts over array arguments. Units are
SI throughout: newtons, kilograms, metres, seconds, pascals.
"""

import equinox as eqx
import jax.numpy as jnp

from .._types import Array, BoolArray, FloatArray, FloatLike
from .constants import STANDARD_GRAVITY

# The public functions do their arithmetic on arrays (`_arrays`) or in unannotated
# helpers: arithmetic on FloatLike (a union of Python numbers and every
# array-like) would be typed as that of any ArrayLike, complex numbers included,
# which mypy is very slow to check.

__all__ = [
    "EjectionBalance",
    "drogue_weight",
    "flight_ejection_balance",
    "flight_ejection_feasible",
    "flight_ejection_velocity",
    "mortar_reaction_load",
    "rocket_weight",
]


def _arrays(*values: FloatLike) -> tuple[Array, ...]:
    """The arguments as JAX arrays (no copy for arrays, tracers stay tracers)."""
    return tuple(jnp.asarray(value) for value in values)


def _safe_sqrt(value, ok):
    """``sqrt(value)`` where ``ok``, else 0, with a finite gradient everywhere (the
    double ``where`` keeps ``sqrt`` away from negative arguments under ``grad``)."""
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, value, 1.0)), 0.0)


# --------------------------------------------------------------------------------------
# Eq. (9): reaction load.
# --------------------------------------------------------------------------------------


def mortar_reaction_load(
    pack_mass: FloatLike,
    ejection_velocity: FloatLike,
    stroke: FloatLike,
) -> FloatArray:
    """F_R = (1/L) [(1/2) (m_p)_G (Delta v)_G^2], eq. (9) (N).

    The theoretical minimum peak reaction load of a mortar on the vehicle: the pack's
    kinetic energy at the muzzle delivered by a constant tube pressure over the
    stroke. The report notes that, when the internal force does not depend on the
    surroundings, the load in flight equals the load in the ground test.

    Args:
        pack_mass: mass of the ejected pack (m_p)_G (kg).
        ejection_velocity: ejection velocity (Delta v)_G (m/s).
        stroke: mortar stroke L (m), > 0.
    """
    pack_mass, ejection_velocity, stroke = _arrays(pack_mass, ejection_velocity, stroke)
    return 0.5 * pack_mass * ejection_velocity**2 / stroke


# --------------------------------------------------------------------------------------
# Eq. (10) = (D6): flight ejection velocity from a ground test.
# --------------------------------------------------------------------------------------


def _ground_bracket(
    ground_pack_weight,
    ground_velocity,
    ground_pressure,
    flight_pressure,
    bore_area,
    stroke,
    gravity,
):
    """{(Delta v)_G^2 + 2 [(p_inf)_G - (p_inf)_F] A_M L / (m_p)_G} of eq. (10)
    (m^2/s^2): twice the mortar's flight energy (D2) per unit ground pack mass."""
    ground_pack_mass = ground_pack_weight / gravity
    return (
        ground_velocity**2
        + 2.0
        * (ground_pressure - flight_pressure)
        * bore_area
        * stroke
        / ground_pack_mass
    )


def flight_ejection_feasible(
    ground_pack_weight: FloatLike,
    flight_pack_weight: FloatLike,
    vehicle_weight: FloatLike,
    ground_velocity: FloatLike,
    ground_pressure: FloatLike,
    flight_pressure: FloatLike,
    bore_area: FloatLike,
    stroke: FloatLike,
    gravity: FloatLike = STANDARD_GRAVITY,
) -> BoolArray:
    """Whether the mortar ejects the pack in flight at all, for eq. (10).

    True when the braces of eq. (10),
    ``(Delta v)_G^2 + 2 [(p_inf)_G - (p_inf)_F] A_M L / (m_p)_G``, are > 0, i.e. when
    the mortar's energy output in flight (E)_F of eq. (D2) is positive. It is false
    only when the flight ambient pressure exceeds the ground-test pressure by more
    than ``(1/2) (m_p)_G (Delta v)_G^2 / (A_M L)``: the ambient pressure then does more
    work against the pack than the ground-test mortar delivered. Same arguments as
    [`flight_ejection_velocity`][deployjax.flight_ejection_velocity] (the flight pack
    and vehicle weights do not matter, they are taken for a uniform signature).
    """
    del flight_pack_weight, vehicle_weight
    ground_pack_weight, ground_velocity = _arrays(ground_pack_weight, ground_velocity)
    bracket = _ground_bracket(
        ground_pack_weight,
        ground_velocity,
        ground_pressure,
        flight_pressure,
        bore_area,
        stroke,
        gravity,
    )
    return bracket > 0.0


def flight_ejection_velocity(
    ground_pack_weight: FloatLike,
    flight_pack_weight: FloatLike,
    vehicle_weight: FloatLike,
    ground_velocity: FloatLike,
    ground_pressure: FloatLike,
    flight_pressure: FloatLike,
    bore_area: FloatLike,
    stroke: FloatLike,
    gravity: FloatLike = STANDARD_GRAVITY,
) -> FloatArray:
    """(Delta v)_F, the ejection velocity in flight predicted from a ground test,
    eq. (10) (= eq. D6) (m/s):

        (Delta v)_F = ( [(W_p)_G / (W_p)_F] [1 + (W_p)_F / W_v]
                        { (Delta v)_G^2 + 2 [(p_inf)_G - (p_inf)_F] A_M L / (m_p)_G }
                      )^(1/2)

    with (m_p)_G = (W_p)_G / g. (Delta v)_F is the pack's velocity relative to the
    vehicle just after ejection, v_v - v_p > 0 (the pack leaves rearward), from the
    energy and momentum balances (D2)-(D5), see
    [`flight_ejection_balance`][deployjax.flight_ejection_balance]. It assumes the
    mortar-tube pressure-displacement history in flight is that of the ground test (the
    ground test is vertical, against a fixed mortar).

    Infeasible ejection: where the braces are <= 0 (see
    [`flight_ejection_feasible`][deployjax.flight_ejection_feasible]) the formula has no
    real value; this function then returns 0.0 (and a zero gradient) rather than NaN.
    Check [`flight_ejection_feasible`][deployjax.flight_ejection_feasible], which takes
    the same arguments, before trusting a zero.

    Args:
        ground_pack_weight: pack weight in the ground test (W_p)_G (N).
        flight_pack_weight: pack weight in flight (W_p)_F (N).
        vehicle_weight: vehicle weight W_v (N), without the pack.
        ground_velocity: ejection velocity measured in the ground test (Delta v)_G
            (m/s).
        ground_pressure: ambient pressure of the ground test (p_inf)_G (Pa).
        flight_pressure: ambient pressure in flight (p_inf)_F (Pa).
        bore_area: mortar cross-section A_M (m^2).
        stroke: mortar stroke L (m).
        gravity: the g that turns (W_p)_G into (m_p)_G (m/s^2); all the weights are
            at this g (default: standard gravity, the report's Earth weights).
    """
    ground_pack_weight, flight_pack_weight, vehicle_weight = _arrays(
        ground_pack_weight, flight_pack_weight, vehicle_weight
    )
    bracket = _ground_bracket(
        ground_pack_weight,
        ground_velocity,
        ground_pressure,
        flight_pressure,
        bore_area,
        stroke,
        gravity,
    )
    squared = (
        (ground_pack_weight / flight_pack_weight)
        * (1.0 + flight_pack_weight / vehicle_weight)
        * bracket
    )
    return _safe_sqrt(squared, bracket > 0.0)


# --------------------------------------------------------------------------------------
# Eqs. (D2)-(D5), solved directly.
# --------------------------------------------------------------------------------------


class EjectionBalance(eqx.Module):
    """Absolute velocities just after a mortar ejection in flight, eqs. (D2)-(D5).

    Attributes:
        pack_velocity: v_p, the pack's absolute velocity (m/s).
        vehicle_velocity: v_v, the vehicle's absolute velocity (m/s).
        energy: the mortar's energy output in flight (E)_F, eq. (D2) (J).
        feasible: whether (E)_F > 0. Where it is not, there is no ejection and both
            velocities are the initial velocity (v_v)_o.
    """

    pack_velocity: FloatArray
    vehicle_velocity: FloatArray
    energy: FloatArray
    feasible: BoolArray

    @property
    def relative_velocity(self) -> FloatArray:
        """v_v - v_p (m/s): the flight ejection velocity (Delta v)_F of eq. (10)."""
        return self.vehicle_velocity - self.pack_velocity


def flight_ejection_balance(
    ground_pack_weight: FloatLike,
    flight_pack_weight: FloatLike,
    vehicle_weight: FloatLike,
    ground_velocity: FloatLike,
    ground_pressure: FloatLike,
    flight_pressure: FloatLike,
    bore_area: FloatLike,
    stroke: FloatLike,
    initial_velocity: FloatLike,
    gravity: FloatLike = STANDARD_GRAVITY,
) -> EjectionBalance:
    """The pack and vehicle velocities after ejection, from eqs. (D2)-(D5) directly.

    A route to eq. (10) that keeps the absolute velocities, without the report's
    final form (D6):

        (E)_G = (1/2) (m_p)_G (Delta v)_G^2                                  (D3)
        (E)_F = (E)_G + [(p_inf)_G - (p_inf)_F] A_M L                        (D2)
        (E)_F = (1/2) (m_p)_F [v_p^2 - (v_v)_o^2] + (1/2) m_v [v_v^2 - (v_v)_o^2]  (D4)
        [m_v + (m_p)_F] (v_v)_o = m_v v_v + (m_p)_F v_p                      (D5)

    Solution: write v_p = (v_v)_o + u_p and v_v = (v_v)_o + u_v. (D5) is
    m_v u_v + (m_p)_F u_p = 0, so the terms of (D4) linear in (v_v)_o,
    (v_v)_o [(m_p)_F u_p + m_v u_v], vanish and (D4) is the quadratic
    (E)_F = (1/2) (m_p)_F u_p^2 + (1/2) m_v u_v^2
    = (1/2) (m_p)_F [1 + (m_p)_F / m_v] u_p^2. Of its two roots, one throws the pack
    forward and one rearward; the pack is ejected rearward (against the flight
    direction, into the wake), so u_p < 0:

        u_p = -(2 (E)_F / ((m_p)_F [1 + (m_p)_F / m_v]))^(1/2),
        u_v = -((m_p)_F / m_v) u_p > 0,

    and v_v - v_p = u_v - u_p > 0 is (Delta v)_F. (Substituting (D5) into (D4) in the
    absolute velocities instead gives the same roots, but the (v_v)_o^2 terms of its
    discriminant cancel and lose digits when (v_v)_o >> (Delta v)_F.)

    Masses are weights over ``gravity``. Where (E)_F <= 0 the mortar cannot eject the
    pack: ``feasible`` is false and both velocities are (v_v)_o.

    Args:
        ground_pack_weight: (W_p)_G, as for `flight_ejection_velocity` (N).
        flight_pack_weight: (W_p)_F, as for `flight_ejection_velocity` (N).
        vehicle_weight: W_v, as for `flight_ejection_velocity` (N).
        ground_velocity: (Delta v)_G, as for `flight_ejection_velocity` (m/s).
        ground_pressure: (p_inf)_G, as for `flight_ejection_velocity` (Pa).
        flight_pressure: (p_inf)_F, as for `flight_ejection_velocity` (Pa).
        bore_area: A_M, as for `flight_ejection_velocity` (m^2).
        stroke: L, as for `flight_ejection_velocity` (m).
        initial_velocity: (v_v)_o, the velocity of vehicle and pack just before
            ejection (m/s).
        gravity: as for `flight_ejection_velocity` (m/s^2).
    """
    return _ejection_balance(
        ground_pack_weight,
        flight_pack_weight,
        vehicle_weight,
        ground_velocity,
        ground_pressure,
        flight_pressure,
        bore_area,
        stroke,
        initial_velocity,
        gravity,
    )


def _ejection_balance(
    ground_pack_weight,
    flight_pack_weight,
    vehicle_weight,
    ground_velocity,
    ground_pressure,
    flight_pressure,
    bore_area,
    stroke,
    initial_velocity,
    gravity,
):
    """`flight_ejection_balance`'s arithmetic (unannotated arguments: see `_arrays`)."""
    ground_pack_weight, ground_velocity = _arrays(ground_pack_weight, ground_velocity)
    ground_pack_mass = ground_pack_weight / gravity
    pack_mass = flight_pack_weight / gravity
    vehicle_mass = vehicle_weight / gravity
    ground_energy = 0.5 * ground_pack_mass * ground_velocity**2  # (D3)
    energy = ground_energy + (ground_pressure - flight_pressure) * bore_area * stroke
    feasible = energy > 0.0  # (D2) above
    mass_ratio = pack_mass / vehicle_mass
    # (D4) with (D5), in velocity changes u = v - (v_v)_o; the rearward root.
    pack_change = -_safe_sqrt(2.0 * energy / (pack_mass * (1.0 + mass_ratio)), feasible)
    vehicle_change = -mass_ratio * pack_change  # (D5)
    return EjectionBalance(
        pack_velocity=initial_velocity + pack_change,
        vehicle_velocity=initial_velocity + vehicle_change,
        energy=energy,
        feasible=feasible,
    )


# --------------------------------------------------------------------------------------
# Eqs. (11) and (12): extractor weights.
# --------------------------------------------------------------------------------------


def drogue_weight(drag_area: FloatLike, dynamic_pressure: FloatLike) -> FloatArray:
    """W_d = 0.12 (C_D A)_d + 0.28e-3 q_inf (C_D A)_d^(3/2), eq. (11) (N).

    The empirical weight of a drogue parachute (the report's ref. 5): the first term
    is the canopy, the second the suspension lines, sized by the drag load.

    Args:
        drag_area: drogue drag area (C_D A)_d (m^2), >= 0.
        dynamic_pressure: free-stream dynamic pressure q_inf (Pa).
    """
    drag_area, dynamic_pressure = _arrays(drag_area, dynamic_pressure)
    return 0.12 * drag_area + 0.28e-3 * dynamic_pressure * drag_area**1.5


def rocket_weight(
    total_impulse: FloatLike,
    specific_impulse: FloatLike,
    mass_fraction: FloatLike,
) -> FloatArray:
    """W_r = I_T / (zeta I_S), eq. (12) (N).

    The initial weight of an extractor rocket (an Earth weight: I_S in seconds is
    exhaust velocity over standard gravity, so the propellant weight is I_T / I_S).

    Args:
        total_impulse: I_T (N s).
        specific_impulse: I_S (s).
        mass_fraction: zeta, propellant mass over initial rocket mass, in (0, 1].
    """
    total_impulse, specific_impulse, mass_fraction = _arrays(
        total_impulse, specific_impulse, mass_fraction
    )
    return total_impulse / (mass_fraction * specific_impulse)
