"""Atmosphere models: density and static pressure as differentiable functions of
altitude."""

import abc
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._types import FloatArray, FloatLike, FloatScalar
from .leaf import as_leaf


class AbstractAtmosphere(eqx.Module):
    """Free-stream density rho(h) and static pressure p(h).

    rho enters the dynamic pressure q = rho v^2 / 2 (eq. A8); p is the p_inf of the
    unfurling resistance, eq. (8).
    """

    #: The model's key in a case file (``[atmosphere] model = ...``).
    model: ClassVar[str]

    @abc.abstractmethod
    def density_at(self, altitude: FloatLike) -> FloatArray:
        """Density (kg/m^3) at ``altitude`` (m)."""

    @abc.abstractmethod
    def pressure_at(self, altitude: FloatLike) -> FloatArray:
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

    def density_at(self, altitude: FloatLike) -> FloatArray:
        return self.density + 0.0 * jnp.asarray(altitude, dtype=float)

    def pressure_at(self, altitude: FloatLike) -> FloatArray:
        return self.pressure + 0.0 * jnp.asarray(altitude, dtype=float)


# --- U.S. Standard Atmosphere 1976, 0-86 km -------------------------------------
#
# Constants of the Standard (NOAA-S/T 76-1562, 1976, section 1.2 and Table 4).
_US76_R_STAR = 8.31432  # universal gas constant R* (J/(mol K))
_US76_M0 = 0.0289644  # sea-level mean molar mass M0 (kg/mol)
_US76_G0 = 9.80665  # g0 (m/s^2; the Standard's g0' is 9.80665 m^2/(s^2 m'))
_US76_R0 = 6356766.0  # effective Earth radius r0 for the geopotential (m)
_US76_T0 = 288.15  # sea-level temperature (K)
_US76_P0 = 101325.0  # sea-level pressure (Pa)
#: g0 M0 / R* (K/m): the hydrostatic constant of the layer formulas.
_US76_GMR = _US76_G0 * _US76_M0 / _US76_R_STAR

#: Base geopotential heights H_b (m') of the seven layers, Table 4.
_US76_H_BASE = np.array([0.0, 11.0, 20.0, 32.0, 47.0, 51.0, 71.0]) * 1e3
#: Molecular-scale temperature gradients L_b (K/m'), Table 4.
_US76_LAPSE = np.array([-6.5, 0.0, 1.0, 2.8, 0.0, -2.8, -2.0]) * 1e-3
#: Top of the model: 86 km geometric altitude (84.852 km' geopotential).
US1976_MAX_ALTITUDE = 86000.0


def _us76_bases() -> tuple[np.ndarray, np.ndarray]:
    """Base molecular-scale temperatures T_M,b (K) and pressures P_b (Pa) of the
    layers, by carrying T0 and p0 up through the layers (in float64 NumPy, once)."""
    temperature = [_US76_T0]
    pressure = [_US76_P0]
    for b in range(len(_US76_H_BASE) - 1):
        dh = _US76_H_BASE[b + 1] - _US76_H_BASE[b]
        t_b, lapse = temperature[-1], _US76_LAPSE[b]
        t_top = t_b + lapse * dh
        if lapse == 0.0:
            p_top = pressure[-1] * np.exp(-_US76_GMR * dh / t_b)
        else:
            p_top = pressure[-1] * (t_b / t_top) ** (_US76_GMR / lapse)
        temperature.append(t_top)
        pressure.append(p_top)
    return np.array(temperature), np.array(pressure)


_US76_T_BASE, _US76_P_BASE = _us76_bases()

#: Ratio M/M0 of the mean molar mass to its sea-level value, 80-86 km geometric
#: (Table 8 of the Standard); 1 below 80 km. Only the kinetic temperature uses it:
#: pressure and density follow from the molecular-scale temperature alone.
_US76_MOLAR_RATIO_Z = np.arange(80.0, 86.01, 0.5) * 1e3
_US76_MOLAR_RATIO = np.array(
    [
        1.000000,
        0.999996,
        0.999989,
        0.999971,
        0.999941,
        0.999909,
        0.999870,
        0.999829,
        0.999786,
        0.999741,
        0.999694,
        0.999641,
        0.999579,
    ]
)


class US1976Atmosphere(AbstractAtmosphere):
    """U.S. Standard Atmosphere 1976 (NOAA/NASA/USAF, NOAA-S/T 76-1562), lower part:
    the seven layers of linear molecular-scale temperature in geopotential height,
    from sea level to 86 km geometric altitude.

    Geometric altitude z (m) becomes geopotential height H = r0 z / (r0 + z), with
    r0 = 6356766 m. In the layer b that contains H (base heights 0, 11, 20, 32, 47,
    51, 71 km', gradients L_b = -6.5, 0, +1.0, +2.8, 0, -2.8, -2.0 K/km') the
    molecular-scale temperature is T_M = T_M,b + L_b (H - H_b) and the hydrostatic
    equation gives

    - P = P_b (T_M,b / T_M)^(g0 M0 / (R* L_b)) when L_b != 0,
    - P = P_b exp(-g0 M0 (H - H_b) / (R* T_M,b)) when L_b = 0,

    with T0 = 288.15 K, P0 = 101325 Pa, R* = 8.31432 J/(mol K), M0 = 0.0289644
    kg/mol, g0 = 9.80665 m/s^2. The layer bases T_M,b, P_b are computed once at import.
    Density is rho = P M0 / (R* T_M).

    Units: altitude in m (geometric, above mean sea level), density in kg/m^3,
    pressure in Pa, temperature in K.

    The model is defined on 0-86 km. Outside it, the end layers' formulas are simply
    extended (the troposphere's below 0, the 71-86 km layer's above 86 km): the values
    stay smooth and differentiable but are not the Standard's (above 86 km they drift
    away from it quickly, and beyond about 180 km T_M reaches zero and the result is
    NaN). Case files are checked against 0-86 km.

    All methods are written in ``jax.numpy``: they accept a scalar or an array of
    altitudes, and they jit, vmap and differentiate; ``jax.grad`` with respect to
    altitude is finite everywhere in the range, layer boundaries and isothermal layers
    included (at a boundary it is the derivative of the layer above).
    """

    model: ClassVar[str] = "us1976"

    @staticmethod
    def _layer(altitude: FloatLike):
        """Geopotential height (m') and the base values of its layer."""
        z = jnp.asarray(altitude, dtype=float)
        h = _US76_R0 * z / (_US76_R0 + z)
        # Index of the layer that contains h: 0 below 11 km' (and below sea level),
        # 6 from 71 km' up. A boundary belongs to the layer above it.
        index = jnp.sum(
            h[..., None] >= jnp.asarray(_US76_H_BASE[1:]), axis=-1, dtype=int
        )
        h_base = jnp.asarray(_US76_H_BASE)[index]
        t_base = jnp.asarray(_US76_T_BASE)[index]
        p_base = jnp.asarray(_US76_P_BASE)[index]
        lapse = jnp.asarray(_US76_LAPSE)[index]
        return h, h_base, t_base, p_base, lapse

    @classmethod
    def _molecular_temperature_and_pressure(cls, altitude: FloatLike):
        h, h_base, t_base, p_base, lapse = cls._layer(altitude)
        dh = h - h_base
        t_m = t_base + lapse * dh
        isothermal = lapse == 0.0
        # "Double where": the power law divides by L_b, so in an isothermal layer it
        # is fed a harmless L_b = 1 and a ratio of 1. Its value is discarded by the
        # outer where, and so is its (finite) gradient; an unguarded branch would give
        # inf * 0 = NaN in the gradient.
        safe_lapse = jnp.where(isothermal, 1.0, lapse)
        safe_ratio = jnp.where(isothermal, 1.0, t_base / t_m)
        p_power = p_base * safe_ratio ** (_US76_GMR / safe_lapse)
        p_exponential = p_base * jnp.exp(-_US76_GMR * dh / t_base)
        pressure = jnp.where(isothermal, p_exponential, p_power)
        return t_m, pressure

    def temperature_at(self, altitude: FloatLike) -> FloatArray:
        """Kinetic temperature (K) at ``altitude`` (m).

        Equal to the molecular-scale temperature T_M below 80 km; from 80 to 86 km it
        is T_M (M/M0), with M/M0 interpolated linearly in Table 8 of the Standard
        (down to 0.999579 at 86 km, where T = 186.87 K). Held at 0.999579 above 86 km.
        """
        t_m, _ = self._molecular_temperature_and_pressure(altitude)
        z = jnp.asarray(altitude, dtype=float)
        ratio = jnp.interp(
            z, jnp.asarray(_US76_MOLAR_RATIO_Z), jnp.asarray(_US76_MOLAR_RATIO)
        )
        return t_m * ratio

    def density_at(self, altitude: FloatLike) -> FloatArray:
        """Density (kg/m^3) at ``altitude`` (m): rho = P M0 / (R* T_M)."""
        t_m, pressure = self._molecular_temperature_and_pressure(altitude)
        return pressure * (_US76_M0 / _US76_R_STAR) / t_m

    def pressure_at(self, altitude: FloatLike) -> FloatArray:
        """Static pressure (Pa) at ``altitude`` (m)."""
        _, pressure = self._molecular_temperature_and_pressure(altitude)
        return pressure


# --- Mars: NASA Glenn Research Center's simple model ------------------------------
#
# "Mars Atmosphere Model - Metric Units", NASA Glenn Research Center, Beginner's
# Guide to Aeronautics (https://www.grc.nasa.gov/www/k-12/airplane/atmosmrm.html),
# a curve fit by Glenn to Mars Global Surveyor measurements of April 1996.
#: Altitude (m) where the Glenn fit changes its temperature formula.
MARS_LAYER_ALTITUDE = 7000.0


class MarsAtmosphere(AbstractAtmosphere):
    """Mars atmosphere after NASA Glenn Research Center's "Mars Atmosphere Model -
    Metric Units" (Beginner's Guide to Aeronautics), a fit to Mars Global Surveyor
    data (April 1996). With h the altitude in m:

    - h > 7000 m:  T = -23.4 - 0.00222 h (deg C),
    - h <= 7000 m: T = -31 - 0.000998 h (deg C),
    - p = 0.699 exp(-0.00009 h) (kPa) at every altitude,
    - rho = p / (0.1921 (T + 273.1)) (kg/m^3, with p in kPa).

    Units here: altitude in m, density in kg/m^3, pressure in Pa (the kPa of the fit
    times 1000), temperature in K (T + 273.15; the density formula keeps the fit's own
    273.1).

    The two temperature formulas do not meet at 7000 m (-37.99 deg C below, -38.94
    deg C above): temperature and density jump there (density by about 0.4 %), as in
    the source; pressure is smooth. At 7000 m itself the lower formula holds. The fit
    is meant for the lower atmosphere (tens of km); beyond about 112 km its
    temperature passes absolute zero.

    Written in ``jax.numpy``: jit-able, vmappable, differentiable; ``jax.grad`` with
    respect to altitude is finite everywhere (one-sided at 7000 m).
    """

    model: ClassVar[str] = "mars"

    @staticmethod
    def _celsius(altitude: FloatLike) -> FloatArray:
        h = jnp.asarray(altitude, dtype=float)
        # Both branches are linear, finite for every h: a single where is safe.
        return jnp.where(
            h > MARS_LAYER_ALTITUDE, -23.4 - 0.00222 * h, -31.0 - 0.000998 * h
        )

    @staticmethod
    def _kilopascal(altitude: FloatLike) -> FloatArray:
        h = jnp.asarray(altitude, dtype=float)
        return 0.699 * jnp.exp(-0.00009 * h)

    def temperature_at(self, altitude: FloatLike) -> FloatArray:
        """Temperature (K) at ``altitude`` (m)."""
        return self._celsius(altitude) + 273.15

    def density_at(self, altitude: FloatLike) -> FloatArray:
        """Density (kg/m^3) at ``altitude`` (m)."""
        return self._kilopascal(altitude) / (0.1921 * (self._celsius(altitude) + 273.1))

    def pressure_at(self, altitude: FloatLike) -> FloatArray:
        """Static pressure (Pa) at ``altitude`` (m)."""
        return 1000.0 * self._kilopascal(altitude)


ATMOSPHERES: dict[str, type[AbstractAtmosphere]] = {
    cls.model: cls for cls in (ConstantAtmosphere, US1976Atmosphere, MarsAtmosphere)
}
