"""The three extraction systems of TN D-5619: mortar, drogue parachute, rocket.

Everything that differs between the systems is declared on
`AbstractExtractionSystem` and implemented by each final class here: the terms of
eq. (1), the extra segment at a rocket's burnout, the drag area in the ground test,
the hardware weight (eqs. (11)-(12) and the mortar weight model), the reaction load
(eq. (9)), the design variables of its design problem, which of its parameters only
the reaction load reads, and whether the vertical ground test can use it. Nothing
outside this module asks which system it has (a test counts it).
"""

import abc
from typing import TYPE_CHECKING, ClassVar, final

import equinox as eqx
import jax.numpy as jnp

from .._types import BoolScalar, FloatScalar, FloatScalarLike
from .constants import STANDARD_GRAVITY
from .leaf import as_leaf, as_optional_leaf
from .relations import drogue_weight, mortar_reaction_load, rocket_weight
from .weights import (
    drogue_pack_weight,
    dynamic_pressure_at_start,
    main_pack_weight,
    mortar_weight,
    mortar_weight_extrapolating,
    weight_model,
)

if TYPE_CHECKING:
    from .case import Case

#: A design variable of a system's design problem: (parameter path, low, high).
DesignBounds = tuple[str, float, float]


class AbstractExtractionSystem(eqx.Module):
    """What pulls (or throws) the bag away from the vehicle.

    Each system supplies the terms of eq. (1) that belong to it: the deployment rate
    at t = 0, the extraction force ``F_T + xi (C_D A) q`` and the mass it adds to
    m_e (eq. A5); and what the analyses around the simulation need of it (weights,
    reaction load, design variables, the ground test).
    """

    #: The system's key in a case file and on the command line.
    kind: ClassVar[str]
    #: Its own design variables, (path, low, high), the first being the one an exact
    #: minimum design solves for (``optimize.SYSTEM_VARIABLES``).
    design_variables: ClassVar[tuple[DesignBounds, ...]]
    #: Its parameters that only the reaction load (eq. (9)) and the flight ejection
    #: balance (eq. (10)) read: the simulation and the failure modes do not.
    reaction_load_only: ClassVar[tuple[str, ...]] = ()
    #: Why the vertical ground test of appendix C cannot use it; None: it can.
    ground_test_refusal: ClassVar[str | None] = None
    #: Deployment rate dx/dt at t = 0 (m/s).
    initial_rate: eqx.AbstractVar[FloatScalar]

    @property
    @abc.abstractmethod
    def burnout_time(self) -> FloatScalar | None:
        """When the extraction force drops (s): a rocket's burnout, which ends an
        integration segment; None for a system without a motor (no such segment)."""

    @abc.abstractmethod
    def extractor_mass(self, time: FloatScalarLike) -> FloatScalar:
        """Mass of the drogue or rocket at ``time`` (kg); m_d or m_r in eq. (A5)."""

    @abc.abstractmethod
    def extraction_force(
        self, dynamic_pressure: FloatScalarLike, burning: BoolScalar
    ) -> FloatScalar:
        """``F_T + xi (C_D A)_{d or r} q_inf`` (N), the first term of eq. (1)."""

    @abc.abstractmethod
    def extractor_drag_area(self) -> FloatScalarLike:
        """(C_D A) of what the bag carries out with it (m^2): the drogue's or the
        rocket's, 0 for a mortar; the drag of the ground test's eq. (C1)."""

    @abc.abstractmethod
    def hardware_weight(self, case: "Case") -> dict[str, FloatScalar]:
        """The system's hardware by component (N, Earth weights), without the
        ``"total"`` ([`system_weight`][deployjax.system_weight])."""

    @abc.abstractmethod
    def weight_extrapolating(self, case: "Case") -> dict[str, BoolScalar]:
        """Which components of `hardware_weight` extrapolate the mortar weight model
        (same keys)."""

    @abc.abstractmethod
    def reaction_load(self, case: "Case") -> FloatScalar:
        """Peak reaction load of the system on the vehicle (N), eq. (9)."""


@final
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
    design_variables: ClassVar[tuple[DesignBounds, ...]] = (
        ("mortar.ejection_velocity", 1.0, 200.0),
    )
    reaction_load_only: ClassVar[tuple[str, ...]] = (
        "mortar.stroke",
        "mortar.bore_area",
    )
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

    @property
    def burnout_time(self) -> None:
        return None

    def extractor_drag_area(self) -> float:
        return 0.0

    def hardware_weight(self, case: "Case") -> dict[str, FloatScalar]:
        """The mortar that ejects the main pack: `mortar_weight` of
        `main_pack_weight` (parachute plus bag)."""
        return {"mortar": mortar_weight(main_pack_weight(case), weight_model(case))}

    def weight_extrapolating(self, case: "Case") -> dict[str, BoolScalar]:
        return {
            "mortar": mortar_weight_extrapolating(
                main_pack_weight(case), self.ejection_velocity
            )
        }

    def reaction_load(self, case: "Case") -> FloatScalar:
        """Eq. (9) with the main pack mass (parachute plus bag, kg), the ejection
        velocity and the stroke."""
        pack_mass = case.parachute.total_mass + case.bag.mass
        return mortar_reaction_load(pack_mass, self.ejection_velocity, self.stroke)


#: Stroke of the mortar that ejects the drogue (m) when ``[drogue] stroke`` is left
#: out of the case file.
DEFAULT_DROGUE_STROKE = 0.3


@final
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
    design_variables: ClassVar[tuple[DesignBounds, ...]] = (
        ("drogue.drag_area", 0.01, 100.0),
    )
    ground_test_refusal: ClassVar[str | None] = (
        "a vertical ground test ejects the pack with a mortar or a rocket, not a drogue"
    )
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

    @property
    def burnout_time(self) -> None:
        return None

    def extractor_drag_area(self) -> FloatScalar:
        return self.drag_area

    def hardware_weight(self, case: "Case") -> dict[str, FloatScalar]:
        """The drogue canopy by eq. (11) at `dynamic_pressure_at_start`, and the
        mortar that ejects the drogue, `mortar_weight` of `drogue_pack_weight` (an
        extrapolation of the mortar weight model: a drogue pack is far lighter than
        the mortars it was fitted to)."""
        return {
            "drogue": drogue_weight(self.drag_area, dynamic_pressure_at_start(case)),
            "drogue_mortar": mortar_weight(
                drogue_pack_weight(case), weight_model(case)
            ),
        }

    def weight_extrapolating(self, case: "Case") -> dict[str, BoolScalar]:
        return {
            "drogue": jnp.asarray(False),
            "drogue_mortar": mortar_weight_extrapolating(
                drogue_pack_weight(case), self.initial_rate
            ),
        }

    def reaction_load(self, case: "Case") -> FloatScalar:
        """Eq. (9) for the drogue's mortar: the drogue mass, its initial rate and
        `effective_stroke`."""
        return mortar_reaction_load(self.mass, self.initial_rate, self.effective_stroke)


@final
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
    # Thrust only moves the constraints (eq. (12) weighs the impulse alone), so it
    # is a second variable, often at a bound: 500 N to 20 kN (an extractor rocket of
    # the report's class; a higher thrust is a mortar-like kick).
    design_variables: ClassVar[tuple[DesignBounds, ...]] = (
        ("rocket.total_impulse", 10.0, 1.0e5),
        ("rocket.thrust", 500.0, 2.0e4),
    )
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

    def extractor_drag_area(self) -> FloatScalar:
        return self.drag_area

    def hardware_weight(self, case: "Case") -> dict[str, FloatScalar]:
        """The extractor rocket by eq. (12)."""
        return {
            "rocket": rocket_weight(
                self.total_impulse, self.specific_impulse, self.mass_fraction
            )
        }

    def weight_extrapolating(self, case: "Case") -> dict[str, BoolScalar]:
        return {"rocket": jnp.asarray(False)}

    def reaction_load(self, case: "Case") -> FloatScalar:
        """0: an extractor rocket pulls the pack out by thrust and puts no ejection
        load on the vehicle (the report's "very light, if any")."""
        return jnp.zeros_like(self.total_impulse)


#: The extraction system classes by their ``kind`` (the ``[deployment] system`` of a
#: case file).
SYSTEMS: dict[str, type[AbstractExtractionSystem]] = {
    cls.kind: cls for cls in (Mortar, Drogue, Rocket)
}


def other_system_tables(system: AbstractExtractionSystem) -> frozenset[str]:
    """The case-file tables of the systems other than ``system``: a run of
    ``system`` reads none of them."""
    return frozenset(SYSTEMS) - {system.kind}
