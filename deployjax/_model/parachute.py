"""The packed parachute: its sections, and the deployment bag."""

import equinox as eqx
import jax.numpy as jnp

from .._types import Array, Float, FloatScalar
from .leaf import as_leaf, as_optional_leaf


class Section(eqx.Module):
    """One section of the parachute (riser, suspension lines, canopy, ...).

    Sections unfurl in order from the vehicle outward. Within a section the linear
    mass density m' is uniform and the unfurling-resistance parameters of eq. (8) are
    constant (appendix C fits them per interval).

    Attributes:
        name: a label, e.g. ``"suspension lines"``.
        length: unfurled length (m).
        mass: mass (kg).
        friction: bag friction F_fr while this section unfurls (N), eq. (8).
        pressure_parameter: pressure parameter K while this section unfurls (s/m),
            eq. (8) and appendix B.
    """

    name: str = eqx.field(static=True)
    length: FloatScalar = eqx.field(converter=as_leaf)
    mass: FloatScalar = eqx.field(converter=as_leaf)
    friction: FloatScalar = eqx.field(converter=as_leaf)
    pressure_parameter: FloatScalar = eqx.field(converter=as_leaf)

    @property
    def linear_density(self) -> FloatScalar:
        """m' = mass / length (kg/m)."""
        return self.mass / self.length


class Parachute(eqx.Module):
    """The parachute as an ordered tuple of sections, vehicle outward."""

    sections: tuple[Section, ...]

    def __check_init__(self):
        if len(self.sections) == 0:
            raise ValueError("a parachute needs at least one section")

    @property
    def lengths(self) -> Float[Array, " sections"]:
        """Section lengths (m)."""
        return jnp.stack([s.length for s in self.sections])

    @property
    def masses(self) -> Float[Array, " sections"]:
        """Section masses (kg)."""
        return jnp.stack([s.mass for s in self.sections])

    @property
    def frictions(self) -> Float[Array, " sections"]:
        """Per-section bag friction F_fr (N)."""
        return jnp.stack([s.friction for s in self.sections])

    @property
    def pressure_parameters(self) -> Float[Array, " sections"]:
        """Per-section pressure parameter K (s/m)."""
        return jnp.stack([s.pressure_parameter for s in self.sections])

    @property
    def total_length(self) -> FloatScalar:
        """Length at full stretch (m)."""
        return jnp.sum(self.lengths)

    @property
    def total_mass(self) -> FloatScalar:
        """Mass of the whole parachute (kg)."""
        return jnp.sum(self.masses)


class Bag(eqx.Module):
    """The deployment bag.

    Attributes:
        mass: empty bag mass m_b (kg), part of m_e in eq. (A5).
        drag_area: bag drag area (C_D A)_b (m^2).
        area: bag cross-section A_b (m^2), eq. (8).
        wake_factor: eta, ratio of the bag's drag coefficient in the vehicle wake to
            its free-stream value, eq. (A9).
        attached: whether the bag stays attached to the canopy apex after full
            stretch (the report's remedy for bag-canopy contact): it is then part of
            the mass the stretched lines arrest (`Snatch`). Static.
        canopy_release_load: R, the line tension at the bag that releases the
            canopy from the bag (break ties, locking stows) once the lines are out
            (N); until then the bag is arrested with the canopy in it (the snatch at
            line stretch, `Snatch`). ``None`` (left out): 0, the canopy pays out as
            soon as the lines are out (the report's progressive pay-out). Needs a
            ``[snatch]`` table.
    """

    mass: FloatScalar = eqx.field(converter=as_leaf)
    drag_area: FloatScalar = eqx.field(converter=as_leaf)
    area: FloatScalar = eqx.field(converter=as_leaf)
    wake_factor: FloatScalar = eqx.field(converter=as_leaf)
    attached: bool = eqx.field(static=True, default=True)
    canopy_release_load: FloatScalar | None = eqx.field(
        converter=as_optional_leaf, default=None
    )
