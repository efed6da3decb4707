"""Atmosphere models: values against published tables and independent computations,
and differentiability (grad vs finite differences, vmap, jit)."""

# isort: off
import deployjax as dj  # (first: enables float64 before any array exists)

# isort: on
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import central_difference
from scipy.integrate import quad

from deployjax import ConstantAtmosphere, MarsAtmosphere, US1976Atmosphere
from deployjax.internal import ATMOSPHERES

R0 = 6356766.0  # m, the Standard's r0


def geometric(geopotential):
    """Geometric altitude (m) of a geopotential height (m')."""
    return R0 * geopotential / (R0 - geopotential)


# --------------------------------------------------------------------------------
# U.S. Standard Atmosphere 1976: published values
# --------------------------------------------------------------------------------

# U.S. Standard Atmosphere, 1976 (NOAA-S/T 76-1562), Table I (geometric altitude),
# density rho (kg/m^3) every 5 km, printed to 5 significant digits.
US76_TABLE_DENSITY = {
    0.0: 1.2250,
    5e3: 7.3643e-1,
    10e3: 4.1351e-1,
    15e3: 1.9476e-1,
    20e3: 8.8910e-2,
    25e3: 4.0084e-2,
    30e3: 1.8410e-2,
    35e3: 8.4634e-3,
    40e3: 3.9957e-3,
    45e3: 1.9663e-3,
    50e3: 1.0269e-3,
    55e3: 5.6810e-4,
    60e3: 3.0968e-4,
    65e3: 1.6321e-4,
    70e3: 8.2829e-5,
    75e3: 3.9921e-5,
    80e3: 1.8458e-5,
    85e3: 8.2195e-6,
    86e3: 6.958e-6,
}

# Same Table I: pressure (Pa), 5 significant digits.
US76_TABLE_PRESSURE = {
    0.0: 1.01325e5,
    5e3: 5.4048e4,
    10e3: 2.6500e4,
    20e3: 5.5293e3,
    30e3: 1.1970e3,
    40e3: 2.8714e2,
    50e3: 7.9779e1,
    70e3: 5.2209,
    80e3: 1.0524,
    86e3: 3.7338e-1,
}

# Same Table I: kinetic temperature (K), printed to 0.001 K (86 km: 0.01 K).
US76_TABLE_TEMPERATURE = {
    0.0: 288.150,
    5e3: 255.676,
    10e3: 223.252,
    20e3: 216.650,
    30e3: 226.509,
    40e3: 250.350,
    50e3: 270.650,
    60e3: 247.021,
    70e3: 219.585,
    80e3: 198.639,
    86e3: 186.87,
}

# Table 4 of the Standard: layer bases in geopotential height (m'), base
# molecular-scale temperature (K) and base pressure (Pa).
US76_TABLE4 = [
    (0.0, 288.150, 101325.0),
    (11e3, 216.650, 22632.06),
    (20e3, 216.650, 5474.889),
    (32e3, 228.650, 868.0187),
    (47e3, 270.650, 110.9063),
    (51e3, 270.650, 66.93887),
    (71e3, 214.650, 3.956420),
]

US76 = US1976Atmosphere()


@pytest.mark.parametrize("z, rho", sorted(US76_TABLE_DENSITY.items()))
def test_us1976_density_table(z, rho):
    assert float(US76.density_at(z)) == pytest.approx(rho, rel=1e-4)


@pytest.mark.parametrize("z, p", sorted(US76_TABLE_PRESSURE.items()))
def test_us1976_pressure_table(z, p):
    assert float(US76.pressure_at(z)) == pytest.approx(p, rel=1e-4)


@pytest.mark.parametrize("z, t", sorted(US76_TABLE_TEMPERATURE.items()))
def test_us1976_temperature_table(z, t):
    assert float(US76.temperature_at(z)) == pytest.approx(t, abs=6e-3)


#: Table 8 of the Standard: the molecular-weight ratio M/M0 at 80 to 86 km
#: geometric, every 0.5 km (below 80 km it is 1).
US76_TABLE8_RATIO = {
    80.0e3: 1.000000,
    80.5e3: 0.999996,
    81.0e3: 0.999989,
    81.5e3: 0.999971,
    82.0e3: 0.999941,
    82.5e3: 0.999909,
    83.0e3: 0.999870,
    83.5e3: 0.999829,
    84.0e3: 0.999786,
    84.5e3: 0.999741,
    85.0e3: 0.999694,
    85.5e3: 0.999641,
    86.0e3: 0.999579,
}


@pytest.mark.parametrize("z, ratio", sorted(US76_TABLE8_RATIO.items()))
def test_us1976_kinetic_temperature_above_80_km(z, ratio):
    """T = T_M (M / M0) above 80 km (the Standard's eq. 22), with T_M from its
    layer 6 (214.65 K at 71 km', -2.0 K/km', up to 86 km geometric: 84.852 km',
    84852.05 m' with r0) and M/M0 from its Table 8: the suite's temperature table
    has 86 km alone."""
    height = R0 * z / (R0 + z)
    molecular = 214.65 - 2.0e-3 * (height - 71000.0)
    assert float(US76.temperature_at(z)) == pytest.approx(molecular * ratio, abs=1e-9)


def test_us1976_sea_level_exact():
    assert float(US76.pressure_at(0.0)) == 101325.0
    assert float(US76.temperature_at(0.0)) == 288.15
    # rho0 = p0 M0 / (R* T0) = 1.2250 kg/m^3 (the Standard's sea-level density)
    assert float(US76.density_at(0.0)) == pytest.approx(
        101325.0 * 0.0289644 / (8.31432 * 288.15), rel=1e-14
    )


@pytest.mark.parametrize("h_base, t_base, p_base", US76_TABLE4)
def test_us1976_layer_bases(h_base, t_base, p_base):
    z = geometric(h_base)
    assert float(US76.pressure_at(z)) == pytest.approx(p_base, rel=2e-6)
    assert float(US76.temperature_at(z)) == pytest.approx(t_base, abs=1e-6)
    # and continuity across the boundary: 1 mm below gives nearly the same values
    for f in (US76.pressure_at, US76.density_at, US76.temperature_at):
        assert float(f(z - 1e-3)) == pytest.approx(float(f(z)), rel=1e-6)


# Independent check: integrate the hydrostatic equation d(ln p)/dH = -g0 M0 /(R* T_M)
# numerically (scipy quad) for a piecewise-linear T_M(H), instead of the closed-form
# layer formulas.
_H = np.array([0.0, 11e3, 20e3, 32e3, 47e3, 51e3, 71e3, 84852.0, 200e3])
_L = np.array([-6.5, 0.0, 1.0, 2.8, 0.0, -2.8, -2.0, -2.0]) * 1e-3


def _tm_reference(h):
    t = 288.15
    for k in range(len(_L)):
        if h <= _H[k + 1] or k == len(_L) - 1:
            return t + _L[k] * (h - _H[k])
        t += _L[k] * (_H[k + 1] - _H[k])
    raise AssertionError


def _reference_p_rho(z):
    h = R0 * z / (R0 + z)
    gmr = 9.80665 * 0.0289644 / 8.31432
    breaks = [b for b in _H[1:-2] if 0.0 < b < h]
    integral, _ = quad(
        lambda s: 1.0 / _tm_reference(s),
        0.0,
        h,
        points=breaks or None,
        epsabs=0.0,
        epsrel=1e-13,
        limit=200,
    )
    p = 101325.0 * np.exp(-gmr * integral)
    rho = p * 0.0289644 / (8.31432 * _tm_reference(h))
    return p, rho


@pytest.mark.parametrize("z", np.linspace(0.0, 86e3, 44))
def test_us1976_against_hydrostatic_integration(z):
    p, rho = _reference_p_rho(z)
    assert float(US76.pressure_at(z)) == pytest.approx(p, rel=1e-10)
    assert float(US76.density_at(z)) == pytest.approx(rho, rel=1e-10)


def test_us1976_against_ambiance():
    # ambiance implements ICAO 1993 = US 1976 up to 80 km geopotential (81.02 km
    # geometric); its layer-base pressures are rounded to 6 digits.
    ambiance = pytest.importorskip("ambiance")
    z = np.linspace(0.0, 81e3, 811)
    ref = ambiance.Atmosphere(z)
    np.testing.assert_allclose(US76.pressure_at(z), ref.pressure, rtol=2e-5)
    np.testing.assert_allclose(US76.density_at(z), ref.density, rtol=2e-5)
    below_80 = z <= 80e3  # kinetic = molecular-scale temperature there
    np.testing.assert_allclose(
        US76.temperature_at(z)[below_80], ref.temperature[below_80], rtol=1e-12
    )


def test_us1976_case_files_reach_the_models_top():
    # The case file's altitude range for "us1976" is the model's own, 0 to 86 km
    # (the Standard's tables end at 86 km): 86000 m is accepted, the next float is
    # refused with the range in the message.
    data = dj.case_to_dict(dj.default_case())
    data["atmosphere"] = {"model": "us1976"}
    data["flight"]["altitude"] = 86000.0
    assert isinstance(dj.case_from_dict(data).atmosphere, US1976Atmosphere)
    data["flight"]["altitude"] = float(np.nextafter(86000.0, np.inf))
    with pytest.raises(
        dj.CaseError, match=r"flight\.altitude: must be in \[0, 86000\]"
    ):
        dj.case_from_dict(data)


def test_us1976_extrapolates_outside_range():
    for z in (-500.0, 90e3):
        for f in (US76.pressure_at, US76.density_at, US76.temperature_at):
            assert np.isfinite(float(f(z)))
            assert np.isfinite(float(jax.grad(f)(z)))
    assert float(US76.pressure_at(-500.0)) > 101325.0
    assert float(US76.pressure_at(90e3)) < float(US76.pressure_at(86e3))


# --------------------------------------------------------------------------------
# Mars (NASA Glenn)
# --------------------------------------------------------------------------------

MARS = MarsAtmosphere()


def _glenn_numpy(h):
    """NASA Glenn "Mars Atmosphere Model - Metric Units", written out in NumPy:
    T (deg C), p (kPa), rho (kg/m^3)."""
    h = np.asarray(h, dtype=float)
    t = np.where(h > 7000.0, -23.4 - 0.00222 * h, -31.0 - 0.000998 * h)
    p = 0.699 * np.exp(-0.00009 * h)
    rho = p / (0.1921 * (t + 273.1))
    return t, p, rho


def test_mars_against_glenn_formulas():
    h = np.concatenate([np.linspace(-1e3, 60e3, 611), [6999.0, 7000.0, 7001.0]])
    t, p, rho = _glenn_numpy(h)
    np.testing.assert_allclose(MARS.pressure_at(h), 1000.0 * p, rtol=1e-14)
    np.testing.assert_allclose(MARS.density_at(h), rho, rtol=1e-14)
    np.testing.assert_allclose(MARS.temperature_at(h), t + 273.15, rtol=1e-14)


def test_mars_hand_checked():
    # h = 0: T = -31 C, p = 0.699 kPa, rho = 0.699 / (0.1921 * 242.1) = 0.0150299
    assert float(MARS.pressure_at(0.0)) == pytest.approx(699.0, rel=1e-14)
    assert float(MARS.temperature_at(0.0)) == pytest.approx(242.15, rel=1e-14)
    assert float(MARS.density_at(0.0)) == pytest.approx(0.0150299, rel=1e-5)
    # h = 10 km: T = -23.4 - 22.2 = -45.6 C, p = 0.699 e^-0.9 = 0.284192 kPa,
    # rho = 0.284192 / (0.1921 * 227.5) = 0.00650284
    assert float(MARS.temperature_at(10e3)) == pytest.approx(227.55, rel=1e-14)
    assert float(MARS.pressure_at(10e3)) == pytest.approx(284.192, rel=1e-5)
    assert float(MARS.density_at(10e3)) == pytest.approx(0.00650284, rel=1e-5)
    # 7000 m belongs to the lower formula: -31 - 6.986 = -37.986 C
    assert float(MARS.temperature_at(7000.0)) == pytest.approx(273.15 - 37.986)


# --------------------------------------------------------------------------------
# Constant
# --------------------------------------------------------------------------------


def test_constant_returns_the_constant():
    atm = ConstantAtmosphere(density=1.1, pressure=9.0e4)
    for z in (-1e3, 0.0, 5e3, 1e5):
        assert float(atm.density_at(z)) == 1.1
        assert float(atm.pressure_at(z)) == 9.0e4
    z = jnp.linspace(0.0, 1e4, 7)
    np.testing.assert_array_equal(atm.density_at(z), np.full(7, 1.1))
    assert float(jax.grad(atm.density_at)(3.0e3)) == 0.0
    assert float(jax.grad(atm.pressure_at)(3.0e3)) == 0.0


def test_registry_and_no_constructor_arguments():
    assert ATMOSPHERES == {
        "constant": ConstantAtmosphere,
        "us1976": US1976Atmosphere,
        "mars": MarsAtmosphere,
    }
    US1976Atmosphere()
    MarsAtmosphere()
    assert jax.tree_util.tree_leaves(US1976Atmosphere()) == []
    assert jax.tree_util.tree_leaves(MarsAtmosphere()) == []


# --------------------------------------------------------------------------------
# Differentiability, vmap, jit (all three models)
# --------------------------------------------------------------------------------

_US76_BOUNDARIES = [geometric(h) for h, _, _ in US76_TABLE4[1:]]
US76_GRAD_ALTITUDES = [
    0.0,
    1.0,
    5e3,
    15e3,
    25e3,
    49e3,
    60e3,
    80.25e3,
    83.25e3,
    85999.0,
] + [b + d for b in _US76_BOUNDARIES for d in (-1.0, 1.0)]
MARS_GRAD_ALTITUDES = [0.0, 1e3, 6999.0, 7001.0, 20e3, 50e3]
CONSTANT = ConstantAtmosphere(density=0.9, pressure=7.0e4)

CASES = (
    [(US76, z) for z in US76_GRAD_ALTITUDES]
    + [(MARS, z) for z in MARS_GRAD_ALTITUDES]
    + [(CONSTANT, z) for z in (0.0, 1e4)]
)


def _methods(atm):
    names = ["density_at", "pressure_at"]
    if hasattr(atm, "temperature_at"):
        names.append("temperature_at")
    return [getattr(atm, n) for n in names]


@pytest.mark.parametrize(
    "atm, z", CASES, ids=[f"{type(a).__name__}-{z:.0f}" for a, z in CASES]
)
def test_grad_matches_central_differences(atm, z):
    for f in _methods(atm):
        g = float(jax.grad(f)(z))
        assert np.isfinite(g)
        fd = central_difference(f, z, 1e-3)
        assert g == pytest.approx(fd, rel=1e-6, abs=1e-12 * abs(float(f(z))))


@pytest.mark.parametrize("z", _US76_BOUNDARIES + [0.0, 86e3])
def test_us1976_grad_exactly_at_boundaries(z):
    for f in _methods(US76):
        g = jax.grad(f)(z)
        assert np.isfinite(float(g)), (f, z)
        # At a boundary the derivative is the layer above's (or below's, where
        # rounding puts H just under H_b): it matches one of the one-sided
        # differences.
        step = 1e-3
        forward = (float(f(z + step)) - float(f(z))) / step
        backward = (float(f(z)) - float(f(z - step))) / step
        scale = max(abs(forward), abs(backward), 1e-300)
        assert min(abs(float(g) - forward), abs(float(g) - backward)) <= 1e-5 * scale
    # pressure is C1 (dp/dz = -rho g): its gradient matches the central difference
    assert float(jax.grad(US76.pressure_at)(z)) == pytest.approx(
        central_difference(US76.pressure_at, z, 1e-3), rel=1e-6
    )


# The Standard's Table 4: the molecular-scale temperature gradient L_b (K/km') of
# the layer whose base is H_b, for the two bases that a float64 altitude maps onto
# exactly (for 20, 32, 47 and 51 km' the computed H steps over H_b from one
# altitude to the next).
US76_LAPSE_ABOVE = {11e3: 0.0, 71e3: -2.0}


def _altitude_at_exact_base(h_base: float) -> float:
    """A geometric altitude whose geopotential height, as float64 arithmetic computes
    it (H = r0 z / (r0 + z)), is H_b exactly: the neighbours of ``geometric(H_b)``
    are searched ulp by ulp."""
    z = geometric(h_base)
    for _ in range(64):
        h = R0 * z / (R0 + z)
        if h == h_base:
            return z
        z = np.nextafter(z, np.inf if h < h_base else -np.inf)
    raise AssertionError(f"no float64 altitude maps to H = {h_base} exactly")


@pytest.mark.parametrize("h_base", sorted(US76_LAPSE_ABOVE))
def test_us1976_a_layer_base_belongs_to_the_layer_above(h_base):
    # Exactly at H_b the temperature's slope is the upper layer's L_b (dT/dz = L_b
    # dH/dz, dH/dz = (r0 / (r0 + z))^2), not the lower layer's: the rule the model
    # states, and the side every one-sided difference above the base sees.
    z = _altitude_at_exact_base(h_base)
    slope = float(jax.grad(US76.temperature_at)(z))
    expected = US76_LAPSE_ABOVE[h_base] * 1e-3 * (R0 / (R0 + z)) ** 2
    assert slope == pytest.approx(expected, rel=1e-12, abs=1e-15), (h_base, slope)


def test_us1976_grad_in_isothermal_layers():
    # The isothermal layers take the exponential branch; the power-law branch must
    # not leak NaN (0 lapse rate) into their gradients.
    # (1e-6 m inside: converting a base height to geometric altitude and back may
    # round to the layer below, whose gradient is not zero.)
    for z in (
        geometric(11e3) + 1e-6,
        15e3,
        geometric(20e3) - 1e-6,
        geometric(47e3) + 1e-6,
        49e3,
    ):
        assert float(jax.grad(US76.temperature_at)(z)) == 0.0
        assert np.isfinite(float(jax.grad(US76.density_at)(z)))
        assert np.isfinite(float(jax.grad(US76.pressure_at)(z)))
        # dp/dz = -rho g(z) for the hydrostatic atmosphere
        g_z = 9.80665 * (R0 / (R0 + z)) ** 2
        assert float(jax.grad(US76.pressure_at)(z)) == pytest.approx(
            -float(US76.density_at(z)) * g_z, rel=1e-10
        )


def test_mars_grad_at_7000():
    for f in _methods(MARS):
        g = float(jax.grad(f)(7000.0))
        assert np.isfinite(g)
        backward = (float(f(7000.0)) - float(f(7000.0 - 1e-3))) / 1e-3
        assert g == pytest.approx(backward, rel=1e-5)


def test_second_derivatives_finite():
    for z in _US76_BOUNDARIES + [15e3, 49e3]:
        assert np.isfinite(float(jax.grad(jax.grad(US76.density_at))(z)))
    assert np.isfinite(float(jax.grad(jax.grad(MARS.density_at))(7000.0)))


ALL_MODELS = [US76, MARS, CONSTANT]


@pytest.mark.parametrize("atm", ALL_MODELS, ids=lambda a: type(a).__name__)
def test_vmap_equals_loop(atm):
    z = jnp.asarray(
        [-100.0, 0.0, 3e3, 7e3, 11e3, geometric(11e3), 20e3, 47e3, 51e3, 71e3, 86e3]
    )
    for f in _methods(atm):
        batched = jax.vmap(f)(z)
        looped = np.array([float(f(zi)) for zi in z])
        np.testing.assert_allclose(batched, looped, rtol=1e-15)
        np.testing.assert_allclose(f(z), looped, rtol=1e-15)  # plain array input
        grads = jax.vmap(jax.grad(f))(z)
        np.testing.assert_allclose(
            grads, np.array([float(jax.grad(f)(zi)) for zi in z]), rtol=1e-15
        )
        assert np.all(np.isfinite(grads))


@pytest.mark.parametrize("atm", ALL_MODELS, ids=lambda a: type(a).__name__)
def test_jit(atm):
    z = np.array([0.0, 6999.0, 7000.0, 11e3, 40e3, 85e3])
    for f in _methods(atm):
        # (a lambda: a bound method of a module with array fields is not hashable)
        jf = jax.jit(lambda z, f=f: f(z))
        jg = jax.jit(jax.grad(lambda z, f=f: f(z)))
        for zi in z:
            assert float(jf(zi)) == pytest.approx(float(f(zi)), rel=1e-14)
            assert float(jg(zi)) == pytest.approx(float(jax.grad(f)(zi)), rel=1e-12)


@pytest.mark.parametrize("atm", ALL_MODELS, ids=lambda a: type(a).__name__)
def test_model_as_jit_argument(atm):
    # The model is a pytree inside a Case: it must pass through jit as an argument.
    @jax.jit
    def q(model, altitude, speed):
        return 0.5 * model.density_at(altitude) * speed**2

    assert float(q(atm, 2e3, 100.0)) == pytest.approx(
        0.5 * float(atm.density_at(2e3)) * 1e4, rel=1e-14
    )


def test_float64():
    assert US76.density_at(1e3).dtype == jnp.float64
    assert MARS.density_at(1e3).dtype == jnp.float64
