"""Atmosphere models: density and static pressure as differentiable functions of
altitude."""

import abc
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from ._leaf import as_leaf
from ._types import FloatScalar, FloatScalarLike


class AbstractAtmosphere(eqx.Module):
    """Free-stream density rho(h) and static pressure p(h).

    rho enters the dynamic pressure q = rho v^2 / 2 (eq. A8); p is the p_inf of the
    unfurling resistance, eq. (8).
    """

    #: The model's key in a case file (``[atmosphere] model = ...``).
    model: ClassVar[str]

    @abc.abstractmethod
    def density_at(self, altitude: FloatScalarLike) -> FloatScalar:
        """Density (kg/m^3) at ``altitude`` (m)."""

    @abc.abstractmethod
    def pressure_at(self, altitude: FloatScalarLike) -> FloatScalar:
        """Static pressure (Pa) at ``altitude`` (m)."""


class ConstantAtmosphere(AbstractAtmosphere):
    """The same density and pressure at every altitude (a test chamber, or a short
    deployment in which the altitude barely changes).

    Attributes:
        density: kg/m^3.
        pressure: Pa.
    """

    model: ClassVar[str] = "constant"
    density: FloatScalar = eqx.field(converter=as_leaf)
    pressure: FloatScalar = eqx.field(converter=as_leaf)

    def density_at(self, altitude: FloatScalarLike) -> FloatScalar:
        return self.density + 0.0 * jnp.asarray(altitude, dtype=float)

    def pressure_at(self, altitude: FloatScalarLike) -> FloatScalar:
        return self.pressure + 0.0 * jnp.asarray(altitude, dtype=float)


class US1976Atmosphere(AbstractAtmosphere):
    """U.S. Standard Atmosphere 1976, 0-86 km geometric altitude. (stub)"""

    model: ClassVar[str] = "us1976"

    def density_at(self, altitude: FloatScalarLike) -> FloatScalar:
        raise NotImplementedError

    def pressure_at(self, altitude: FloatScalarLike) -> FloatScalar:
        raise NotImplementedError


class MarsAtmosphere(AbstractAtmosphere):
    """NASA Glenn's fit of the Mars atmosphere. (stub)"""

    model: ClassVar[str] = "mars"

    def density_at(self, altitude: FloatScalarLike) -> FloatScalar:
        raise NotImplementedError

    def pressure_at(self, altitude: FloatScalarLike) -> FloatScalar:
        raise NotImplementedError


ATMOSPHERES: dict[str, type[AbstractAtmosphere]] = {
    cls.model: cls for cls in (ConstantAtmosphere, US1976Atmosphere, MarsAtmosphere)
}
