"""The vehicle, its flight state at the start of deployment, and the planet."""

import equinox as eqx
import jax.numpy as jnp

from .._types import FloatScalar
from .constants import STANDARD_GRAVITY
from .leaf import as_leaf


class Planet(eqx.Module):
    """The planet the deployment happens on.

    Attributes:
        gravity: acceleration of gravity g (m/s^2); appears as g sin(gamma) in eq. (2).
    """

    gravity: FloatScalar = eqx.field(converter=as_leaf, default=STANDARD_GRAVITY)


class Flight(eqx.Module):
    """The vehicle's flight state at t = 0, the instant the pack leaves the vehicle.

    Attributes:
        velocity: vehicle speed v_v (m/s).
        altitude: altitude h (m).
        flight_path_angle: flight-path angle gamma (degrees, positive climbing). The
            report's motion is linear: gamma is held constant during deployment.
    """

    velocity: FloatScalar = eqx.field(converter=as_leaf)
    altitude: FloatScalar = eqx.field(converter=as_leaf)
    flight_path_angle: FloatScalar = eqx.field(converter=as_leaf, default=0.0)

    @property
    def sin_flight_path_angle(self) -> FloatScalar:
        """sin(gamma), with gamma converted from degrees."""
        return jnp.sin(jnp.deg2rad(self.flight_path_angle))


class Vehicle(eqx.Module):
    """The vehicle the parachute is deployed from.

    Attributes:
        mass: vehicle mass m_v (kg).
        drag_area: vehicle drag area (C_D A)_v (m^2).
    """

    mass: FloatScalar = eqx.field(converter=as_leaf)
    drag_area: FloatScalar = eqx.field(converter=as_leaf)
