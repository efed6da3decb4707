"""The three extraction systems of TN D-5619: mortar, drogue parachute, rocket."""

import abc
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from .._types import BoolScalar, FloatScalar, FloatScalarLike
from .constants import STANDARD_GRAVITY
from .leaf import as_leaf, as_optional_leaf


class AbstractExtractionSystem(eqx.Module):
    """What pulls (or throws) the bag away from the vehicle.

    Each system supplies the terms of eq. (1) that belong to it: the deployment rate
    at t = 0, the extraction force ``F_T + xi (C_D A) q`` and the mass it adds to
    m_e (eq. A5).
    """

    #: The system's key in a case file and on the command line.
    kind: ClassVar[str]
    #: Deployment rate dx/dt at t = 0 (m/s).
    initial_rate: eqx.AbstractVar[FloatScalar]

    @abc.abstractmethod
    def extractor_mass(self, time: FloatScalarLike) -> FloatScalar:
        """Mass of the drogue or rocket at ``time`` (kg); m_d or m_r in eq. (A5)."""

    @abc.abstractmethod
    def extraction_force(
        self, dynamic_pressure: FloatScalarLike, burning: BoolScalar
    ) -> FloatScalar:
        """``F_T + xi (C_D A)_{d or r} q_inf`` (N), the first term of eq. (1)."""


class Mortar(AbstractExtractionSystem):
    """Forced ejection: the pack leaves the vehicle at the ejection velocity.

    The mortar acts only before t = 0 (over its stroke); the simulation starts with
    the pack moving at ``ejection_velocity`` relative to the vehicle.

    Attributes:
        ejection_velocity: (Delta v), the deployment rate at t = 0 (m/s).
        stroke: mortar stroke L (m), eqs. (9)-(10).
        bore_area: mortar cross-section A_M (m^2), eq. (10).
    """

    kind: ClassVar[str] = "mortar"
    ejection_velocity: FloatScalar = eqx.field(converter=as_leaf)
    stroke: FloatScalar = eqx.field(converter=as_leaf)
    bore_area: FloatScalar = eqx.field(converter=as_leaf)

    # An eqx.AbstractVar may be implemented by a property (mypy reads it as a field).
    @property  # type: ignore[misc]
    def initial_rate(self) -> FloatScalar:  # type: ignore[override]
        return self.ejection_velocity

    def extractor_mass(self, time: FloatScalarLike) -> FloatScalar:
        return jnp.zeros_like(self.ejection_velocity)

    def extraction_force(
        self, dynamic_pressure: FloatScalarLike, burning: BoolScalar
    ) -> FloatScalar:
        return jnp.zeros_like(self.ejection_velocity)


#: Stroke of the mortar that ejects the drogue (m) when ``[drogue] stroke`` is left
#: out of the case file.
DEFAULT_DROGUE_STROKE = 0.3


class Drogue(AbstractExtractionSystem):
    """Extraction by a drogue parachute in the vehicle wake.

    Attributes:
        drag_area: drogue drag area (C_D A)_d (m^2).
        wake_factor: xi, drogue drag coefficient in the wake over its free-stream value
            (eq. A10).
        mass: drogue mass m_d (kg).
        initial_rate: deployment rate at t = 0 (m/s), given by the drogue's own
            ejection.
        stroke: stroke of the drogue's mortar L (m), for its reaction load, eq. (9).
            Optional: ``None`` (the key left out of the case file) means
            `DEFAULT_DROGUE_STROKE`, 0.3 m, and adds no parameter to the case;
            see [`effective_stroke`][deployjax.Drogue.effective_stroke]. The simulation
            does not read it.
    """

    kind: ClassVar[str] = "drogue"
    drag_area: FloatScalar = eqx.field(converter=as_leaf)
    wake_factor: FloatScalar = eqx.field(converter=as_leaf)
    mass: FloatScalar = eqx.field(converter=as_leaf)
    initial_rate: FloatScalar = eqx.field(converter=as_leaf)
    stroke: FloatScalar | None = eqx.field(converter=as_optional_leaf, default=None)

    @property
    def effective_stroke(self) -> FloatScalar:
        """``stroke``, or `DEFAULT_DROGUE_STROKE` when it is ``None`` (m)."""
        if self.stroke is None:
            return jnp.asarray(DEFAULT_DROGUE_STROKE, dtype=float)
        return self.stroke

    def extractor_mass(self, time: FloatScalarLike) -> FloatScalar:
        return self.mass

    def extraction_force(
        self, dynamic_pressure: FloatScalarLike, burning: BoolScalar
    ) -> FloatScalar:
        return self.wake_factor * self.drag_area * dynamic_pressure


class Rocket(AbstractExtractionSystem):
    """Extraction by a rocket motor of constant thrust.

    Thrust ``F_T`` lasts until the total impulse is spent, at the burnout time
    ``I_T / F_T``. The initial mass is ``W_r / g0`` with ``W_r = I_T / (zeta I_S)``
    from eq. (12); the mass falls at ``F_T / (I_S g0)`` while burning
    (g0 = 9.80665 m/s^2 whatever the planet, as I_S is in seconds).

    Attributes:
        total_impulse: I_T (N s).
        thrust: F_T (N).
        specific_impulse: I_S (s).
        mass_fraction: zeta, propellant mass over initial rocket mass.
        drag_area: rocket drag area (C_D A)_r (m^2).
        wake_factor: xi for the rocket (eq. A10).
        initial_rate: deployment rate at t = 0 (m/s).
    """

    kind: ClassVar[str] = "rocket"
    total_impulse: FloatScalar = eqx.field(converter=as_leaf)
    thrust: FloatScalar = eqx.field(converter=as_leaf)
    specific_impulse: FloatScalar = eqx.field(converter=as_leaf)
    mass_fraction: FloatScalar = eqx.field(converter=as_leaf)
    drag_area: FloatScalar = eqx.field(converter=as_leaf)
    wake_factor: FloatScalar = eqx.field(converter=as_leaf)
    initial_rate: FloatScalar = eqx.field(converter=as_leaf)

    @property
    def burnout_time(self) -> FloatScalar:
        """t_b = I_T / F_T (s)."""
        return self.total_impulse / self.thrust

    @property
    def initial_mass(self) -> FloatScalar:
        """W_r / g0 (kg), eq. (12)."""
        return self.total_impulse / (
            self.mass_fraction * self.specific_impulse * STANDARD_GRAVITY
        )

    @property
    def propellant_mass(self) -> FloatScalar:
        """I_T / (I_S g0) (kg)."""
        return self.total_impulse / (self.specific_impulse * STANDARD_GRAVITY)

    def extractor_mass(self, time: FloatScalarLike) -> FloatScalar:
        burned_time = jnp.clip(time, 0.0, self.burnout_time)
        mass_flow = self.thrust / (self.specific_impulse * STANDARD_GRAVITY)
        return self.initial_mass - mass_flow * burned_time

    def extraction_force(
        self, dynamic_pressure: FloatScalarLike, burning: BoolScalar
    ) -> FloatScalar:
        thrust = jnp.where(burning, self.thrust, 0.0)
        return thrust + self.wake_factor * self.drag_area * dynamic_pressure


#: The extraction system classes by their ``kind`` (the ``[deployment] system`` of a
#: case file).
SYSTEMS: dict[str, type[AbstractExtractionSystem]] = {
    cls.kind: cls for cls in (Mortar, Drogue, Rocket)
}
