"""Mortar weight model (calibration, extrapolation flags), system weight breakdowns
and reaction loads of the default case, their gradients, and the case-file keys
``[mortar_weight]`` and ``[drogue] stroke``."""

import tomllib

import equinox as eqx
import jax
import numpy as np
import pytest
from helpers import central_difference

import deployjax  # noqa: F401  (enables float64)
from deployjax import STANDARD_GRAVITY as G0
from deployjax import (
    CaseError,
    MortarWeightModel,
    case_from_dict,
    case_to_dict,
    default_case,
    default_case_text,
    dumps_case,
    gradient_by_path,
    loads_case,
    mortar_weight,
    mortar_weight_extrapolating,
    parameter_paths,
    reaction_load,
    set_parameter,
    system_weight,
    system_weight_extrapolating,
)
from deployjax.internal import (
    CALIBRATED_EJECTION_VELOCITY,
    CALIBRATED_PACK_WEIGHT,
    DEFAULT_DROGUE_STROKE,
    MORTAR_WEIGHT_TABLE,
    dynamic_pressure_at_start,
    main_pack_weight,
)

#: The report's table: parachute weight (N), ejection velocity (m/s), mortar weight (N).
PARACHUTE_WEIGHT = np.array([178.0, 289.0, 334.0])
EJECTION_VELOCITY = np.array([38.0, 34.0, 40.0])
MORTAR_WEIGHT = np.array([81.0, 111.0, 105.0])

#: Least squares by hand: mean x = 801/3 = 267, mean y = 297/3 = 99;
#: Sxy = (-89)(-18) + (22)(12) + (67)(6) = 1602 + 264 + 402 = 2268,
#: Sxx = 89^2 + 22^2 + 67^2 = 7921 + 484 + 4489 = 12894;
#: slope = 2268 / 12894 = 378 / 2149, intercept = 99 - 267 * 378 / 2149 = 111825 / 2149.
HAND_SLOPE = 378.0 / 2149.0  # 0.17589576547231...
HAND_INTERCEPT = 111825.0 / 2149.0  # 52.035830618892...


def data(**tables):
    """The default case file as a dict, with whole tables replaced or added."""
    out = tomllib.loads(default_case_text())
    out.update(tables)
    return out


# --------------------------------------------------------------------------------------
# The mortar weight model.
# --------------------------------------------------------------------------------------


def test_table_is_the_reports():
    assert (
        np.array(MORTAR_WEIGHT_TABLE).tolist()
        == np.stack(
            [PARACHUTE_WEIGHT, EJECTION_VELOCITY, MORTAR_WEIGHT], axis=1
        ).tolist()
    )


def test_calibration_recomputed_with_polyfit():
    slope, intercept = np.polyfit(PARACHUTE_WEIGHT, MORTAR_WEIGHT, 1)
    model = MortarWeightModel()
    assert float(model.slope) == pytest.approx(slope, rel=1e-12)
    assert float(model.intercept) == pytest.approx(intercept, rel=1e-12)
    assert float(model.slope) == pytest.approx(HAND_SLOPE, rel=1e-14)
    assert float(model.intercept) == pytest.approx(HAND_INTERCEPT, rel=1e-14)


def test_model_residuals_on_the_table():
    # Fitted: 52.0358 + 0.175896 * (178, 289, 334) = (83.345, 102.870, 110.785) N;
    # residuals (data - fit): (-2.345, +8.130, -5.785) N, summing to zero.
    fitted = np.asarray(mortar_weight(PARACHUTE_WEIGHT))
    np.testing.assert_allclose(
        MORTAR_WEIGHT - fitted,
        [-2.3452768729641, 8.1302931596091, -5.7850162866450],
        rtol=1e-10,
    )
    assert abs(np.sum(MORTAR_WEIGHT - fitted)) < 1e-10


def test_mortar_weight_by_hand():
    # The default main pack: (5 + 22 + 3) kg * 9.80665 = 294.1995 N;
    # 111825/2149 + (378/2149) * 294.1995 = 52.0358306 + 51.7484463 = 103.7842769 N
    assert float(mortar_weight(294.1995)) == pytest.approx(103.78427687296417, 1e-13)
    # A custom model: 40 N + 0.25 * 200 N = 90 N
    model = MortarWeightModel(intercept=40.0, slope=0.25)
    assert float(mortar_weight(200.0, model)) == pytest.approx(90.0, rel=1e-15)


def test_mortar_weight_gradients():
    model = MortarWeightModel()
    d = jax.grad(mortar_weight)(250.0, model)
    assert float(d) == pytest.approx(
        central_difference(lambda w: mortar_weight(w, model), 250.0), rel=1e-6
    )
    d_model = jax.grad(mortar_weight, argnums=1)(250.0, model)
    # d/d intercept = 1, d/d slope = W_p = 250 N
    assert float(d_model.intercept) == pytest.approx(1.0, rel=1e-14)
    assert float(d_model.slope) == pytest.approx(250.0, rel=1e-14)
    fd_slope = central_difference(
        lambda b: mortar_weight(250.0, MortarWeightModel(model.intercept, b)),
        float(model.slope),
    )
    assert float(d_model.slope) == pytest.approx(fd_slope, rel=1e-6)


def test_calibrated_ranges():
    assert CALIBRATED_PACK_WEIGHT == (175.0, 334.0)
    assert CALIBRATED_EJECTION_VELOCITY == (34.0, 40.0)
    for pack, velocity, _ in MORTAR_WEIGHT_TABLE:
        assert not bool(mortar_weight_extrapolating(pack, velocity))


@pytest.mark.parametrize(
    ("pack", "velocity", "expected"),
    [
        (250.0, 37.0, False),
        (175.0, 34.0, False),  # the corners are in range
        (334.0, 40.0, False),
        (174.9, 37.0, True),
        (334.1, 37.0, True),
        (250.0, 33.9, True),
        (250.0, 40.1, True),
        (9.80665, 5.0, True),  # a 1 kg drogue at 5 m/s
        (1000.0, 100.0, True),
    ],
)
def test_mortar_weight_extrapolating(pack, velocity, expected):
    assert bool(mortar_weight_extrapolating(pack, velocity)) is expected


def test_mortar_weight_extrapolating_vectorized_and_jitted():
    flags = jax.jit(mortar_weight_extrapolating)(
        np.array([100.0, 250.0, 400.0]), np.array([37.0, 37.0, 37.0])
    )
    assert flags.tolist() == [True, False, True]


# --------------------------------------------------------------------------------------
# System weights of the default case.
# --------------------------------------------------------------------------------------


def test_main_pack_and_dynamic_pressure_by_hand():
    case = default_case()
    # (5 + 22) kg parachute + 3 kg bag = 30 kg -> 294.1995 N
    assert float(main_pack_weight(case)) == pytest.approx(294.1995, rel=1e-14)
    # q = 0.5 * 0.004 kg/m^3 * (450 m/s)^2 = 0.002 * 202500 = 405 Pa
    assert float(dynamic_pressure_at_start(case)) == pytest.approx(405.0, rel=1e-14)


def test_system_weight_mortar_by_hand():
    weights = system_weight(default_case(), "mortar")
    assert set(weights) == {"mortar", "total"}
    # 52.0358306 + 0.1758958 * 294.1995 N = 103.7842769 N
    assert float(weights["mortar"]) == pytest.approx(103.78427687296417, rel=1e-13)
    assert float(weights["total"]) == float(weights["mortar"])
    # The default case runs the mortar: system=None is the same.
    assert float(system_weight(default_case())["total"]) == float(weights["total"])


def test_system_weight_drogue_by_hand():
    weights = system_weight(default_case(), "drogue")
    assert set(weights) == {"drogue", "drogue_mortar", "total"}
    # eq. (11): 0.12 * 2 + 0.28e-3 * 405 * 2^1.5 = 0.24 + 0.3207436 = 0.5607436 N
    assert float(weights["drogue"]) == pytest.approx(0.5607436359462179, rel=1e-13)
    # drogue pack 1 kg -> 9.80665 N; 52.0358306 + 0.1758958 * 9.80665
    #   = 52.0358306 + 1.7249482 = 53.7607788 N
    assert float(weights["drogue_mortar"]) == pytest.approx(53.76077882736157, 1e-13)
    # total: 0.5607436 + 53.7607788 = 54.3215225 N
    assert float(weights["total"]) == pytest.approx(54.32152246330779, rel=1e-13)
    assert float(system_weight(default_case("drogue"))["total"]) == pytest.approx(
        54.32152246330779, rel=1e-13
    )


def test_system_weight_rocket_by_hand():
    weights = system_weight(default_case(), "rocket")
    assert set(weights) == {"rocket", "total"}
    # eq. (12): 1500 N s / (0.5 * 200 s) = 15 N
    assert float(weights["rocket"]) == pytest.approx(15.0, rel=1e-15)
    assert float(weights["total"]) == pytest.approx(15.0, rel=1e-15)


def test_system_weight_drogue_uses_the_atmosphere_at_altitude():
    # US 1976 at 30 km: q = 0.5 rho(30 km) v^2, whatever rho the model gives.
    case = case_from_dict(
        data(
            atmosphere={"model": "us1976"}, flight={"velocity": 450.0, "altitude": 3e4}
        )
    )
    rho = float(case.atmosphere.density_at(30000.0))
    q = 0.5 * rho * 450.0**2
    expected = 0.12 * 2.0 + 0.28e-3 * q * 2.0**1.5
    assert float(system_weight(case, "drogue")["drogue"]) == pytest.approx(
        expected, rel=1e-13
    )


def test_system_weight_extrapolation_flags_of_the_default_case():
    case = default_case()
    flags = system_weight_extrapolating(case, "mortar")
    # 294.2 N at 38 m/s: inside 175-334 N and 34-40 m/s.
    assert {k: bool(v) for k, v in flags.items()} == {"mortar": False, "total": False}
    flags = system_weight_extrapolating(case, "drogue")
    # The drogue's mortar: a 9.8 N pack at 5 m/s, far below the table's range.
    assert {k: bool(v) for k, v in flags.items()} == {
        "drogue": False,
        "drogue_mortar": True,
        "total": True,
    }
    flags = system_weight_extrapolating(case, "rocket")
    assert {k: bool(v) for k, v in flags.items()} == {"rocket": False, "total": False}
    # A main mortar at 45 m/s extrapolates.
    fast = set_parameter(case, "mortar.ejection_velocity", 45.0)
    assert bool(system_weight_extrapolating(fast)["mortar"])


def test_system_errors():
    case = case_from_dict({k: v for k, v in data().items() if k != "rocket"})
    with pytest.raises(ValueError, match="no \\[rocket\\] table"):
        system_weight(case, "rocket")
    with pytest.raises(ValueError, match="no \\[rocket\\] table"):
        reaction_load(case, "rocket")
    with pytest.raises(ValueError, match="system must be"):
        system_weight(case, "catapult")


# --------------------------------------------------------------------------------------
# Reaction loads.
# --------------------------------------------------------------------------------------


def test_reaction_load_by_hand():
    case = default_case()
    # mortar: (1/2) 30 kg (38 m/s)^2 / 0.6 m = 21660 / 0.6 = 36100 N
    assert float(reaction_load(case, "mortar")) == pytest.approx(36100.0, rel=1e-14)
    assert float(reaction_load(case)) == pytest.approx(36100.0, rel=1e-14)
    # drogue: (1/2) 1 kg (5 m/s)^2 / 0.3 m (the default stroke) = 41.666... N
    assert DEFAULT_DROGUE_STROKE == 0.3
    assert case.drogue.stroke is None
    assert float(reaction_load(case, "drogue")) == pytest.approx(
        41.666666666666667, rel=1e-14
    )
    # rocket: no ejection load.
    assert float(reaction_load(case, "rocket")) == 0.0


def test_drogue_stroke_key():
    drogue = dict(data()["drogue"], stroke=0.5)
    case = case_from_dict(data(drogue=drogue))
    assert float(case.drogue.stroke) == 0.5
    # (1/2) 1 kg (5 m/s)^2 / 0.5 m = 25 N
    assert float(reaction_load(case, "drogue")) == pytest.approx(25.0, rel=1e-14)
    # The key is a parameter of the case once given ...
    assert "drogue.stroke" in parameter_paths(case, system="drogue")
    changed = set_parameter(case, "drogue.stroke", 0.25)
    assert float(reaction_load(changed, "drogue")) == pytest.approx(50.0, rel=1e-14)
    grad = jax.grad(lambda c: reaction_load(c, "drogue"))(case)
    # d/dL of 12.5 / L = -12.5 / L^2 = -12.5 / 0.25 = -50 N/m
    assert float(grad.drogue.stroke) == pytest.approx(-50.0, rel=1e-13)
    # ... round-trips through a case file ...
    again = loads_case(dumps_case(case))
    assert float(again.drogue.stroke) == 0.5
    # ... and is validated.
    with pytest.raises(CaseError, match="drogue.stroke: must be > 0"):
        case_from_dict(data(drogue=dict(drogue, stroke=0.0)))


def test_default_case_has_no_new_parameters():
    case = default_case()
    assert case.mortar_weight is None
    paths = parameter_paths(case, system="all")
    assert not any(p.startswith("mortar_weight") for p in paths)
    assert "drogue.stroke" not in paths
    out = case_to_dict(case)
    assert "mortar_weight" not in out and "stroke" not in out["drogue"]


# --------------------------------------------------------------------------------------
# Differentiating with respect to the case.
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("system", ["mortar", "drogue", "rocket"])
def test_grad_of_total_weight_is_finite(system):
    case = default_case()
    grad = jax.grad(lambda c: system_weight(c, system)["total"])(case)
    by_path = gradient_by_path(grad, case, system="all")
    assert all(np.isfinite(v) for v in by_path.values())
    assert any(v != 0.0 for v in by_path.values())


def test_grad_of_total_weight_by_hand():
    case = default_case()
    mortar = gradient_by_path(
        jax.grad(lambda c: system_weight(c, "mortar")["total"])(case), case
    )
    # d W_m / d m = slope * g0 for the bag and each section's mass.
    for path in (
        "bag.mass",
        "parachute.sections[0].mass",
        "parachute.sections[1].mass",
    ):
        assert mortar[path] == pytest.approx(HAND_SLOPE * G0, rel=1e-13)
    assert mortar["mortar.ejection_velocity"] == 0.0  # the model ignores it
    drogue = gradient_by_path(
        jax.grad(lambda c: system_weight(c, "drogue")["total"])(case), case, "drogue"
    )
    # d/d(C_D A) = 0.12 + 1.5 * 0.28e-3 * 405 * sqrt(2) = 0.12 + 0.2405577 = 0.3605577
    assert drogue["drogue.drag_area"] == pytest.approx(0.3605577269596635, 1e-13)
    # d/d rho = 0.28e-3 * (1/2) 450^2 * 2^1.5 = 0.28e-3 * 101250 * 2.8284271 = 80.18591
    assert drogue["atmosphere.density"] == pytest.approx(80.1859089865545, 1e-13)
    # d/dv = 0.28e-3 * rho v * 2^1.5 = 0.28e-3 * 1.8 * 2.8284271 = 1.4255273e-3
    assert drogue["flight.velocity"] == pytest.approx(1.4255272708720795e-3, 1e-12)
    # d/d m_d = slope * g0 (the drogue mortar)
    assert drogue["drogue.mass"] == pytest.approx(HAND_SLOPE * G0, rel=1e-13)
    rocket = gradient_by_path(
        jax.grad(lambda c: system_weight(c, "rocket")["total"])(case), case, "rocket"
    )
    # d/d I_T = 1 / (zeta I_S) = 0.01; d/d I_S = -I_T / (zeta I_S^2) = -0.075;
    # d/d zeta = -I_T / (zeta^2 I_S) = -30
    assert rocket["rocket.total_impulse"] == pytest.approx(0.01, rel=1e-14)
    assert rocket["rocket.specific_impulse"] == pytest.approx(-0.075, rel=1e-14)
    assert rocket["rocket.mass_fraction"] == pytest.approx(-30.0, rel=1e-14)


@pytest.mark.parametrize(
    ("system", "path"),
    [
        ("mortar", "parachute.sections[1].mass"),
        ("drogue", "drogue.drag_area"),
        ("drogue", "flight.velocity"),
        ("drogue", "atmosphere.density"),
        ("rocket", "rocket.mass_fraction"),
    ],
)
def test_grad_of_total_weight_against_finite_differences(system, path):
    case = default_case()
    grad = gradient_by_path(
        jax.grad(lambda c: system_weight(c, system)["total"])(case), case, system
    )

    def total(x):
        return system_weight(set_parameter(case, path, x), system)["total"]

    x = float(parameter_paths(case, system=system)[path])
    assert grad[path] == pytest.approx(central_difference(total, x), rel=1e-6)


@pytest.mark.parametrize("system", ["mortar", "drogue"])
def test_grad_of_reaction_load_against_finite_differences(system):
    case = default_case()
    grad = gradient_by_path(
        jax.grad(lambda c: reaction_load(c, system))(case), case, system
    )
    paths = {
        "mortar": ["bag.mass", "mortar.ejection_velocity", "mortar.stroke"],
        "drogue": ["drogue.mass", "drogue.initial_rate"],
    }[system]
    for path in paths:
        x = float(parameter_paths(case, system=system)[path])

        def load(v, path=path):
            return reaction_load(set_parameter(case, path, v), system)

        assert grad[path] == pytest.approx(central_difference(load, x), rel=1e-6)
    # mortar: d F_R / d v = m v / L = 30 * 38 / 0.6 = 1900 N s/m
    if system == "mortar":
        assert grad["mortar.ejection_velocity"] == pytest.approx(1900.0, rel=1e-14)


def test_system_weight_jits():
    total = eqx.filter_jit(lambda c: system_weight(c, "drogue")["total"])
    case = default_case()
    assert float(total(case)) == pytest.approx(54.32152246330779, rel=1e-13)
    faster = set_parameter(case, "flight.velocity", 500.0)
    # q = 0.002 * 250000 = 500 Pa: 0.24 + 0.28e-3 * 500 * 2^1.5 = 0.24 + 0.3959798
    #   = 0.6359798 N, plus the drogue mortar 53.7607788 N = 54.3967586 N
    assert float(total(faster)) == pytest.approx(
        0.24 + 0.14 * 2.0**1.5 + 53.76077882736157, rel=1e-13
    )


# --------------------------------------------------------------------------------------
# The [mortar_weight] table.
# --------------------------------------------------------------------------------------


def test_mortar_weight_table_overrides_the_model():
    case = case_from_dict(data(mortar_weight={"intercept": 40.0, "slope": 0.25}))
    assert float(case.mortar_weight.intercept) == 40.0
    assert float(case.mortar_weight.slope) == 0.25
    # mortar: 40 + 0.25 * 294.1995 = 40 + 73.549875 = 113.549875 N
    assert float(system_weight(case, "mortar")["total"]) == pytest.approx(
        113.549875, rel=1e-14
    )
    # drogue mortar: 40 + 0.25 * 9.80665 = 42.4516625 N
    assert float(system_weight(case, "drogue")["drogue_mortar"]) == pytest.approx(
        42.4516625, rel=1e-14
    )
    # Its coefficients are parameters of the case, for every system.
    for system in ("mortar", "drogue", "rocket"):
        paths = parameter_paths(case, system=system)
        assert "mortar_weight.intercept" in paths and "mortar_weight.slope" in paths
    grad = gradient_by_path(
        jax.grad(lambda c: system_weight(c, "mortar")["total"])(case), case
    )
    assert grad["mortar_weight.intercept"] == pytest.approx(1.0, rel=1e-14)
    assert grad["mortar_weight.slope"] == pytest.approx(294.1995, rel=1e-14)


def test_mortar_weight_table_partial_and_round_trip():
    case = case_from_dict(data(mortar_weight={"slope": 0.2}))
    assert float(case.mortar_weight.intercept) == pytest.approx(HAND_INTERCEPT, 1e-14)
    assert float(case.mortar_weight.slope) == 0.2
    again = loads_case(dumps_case(case))
    assert float(again.mortar_weight.slope) == 0.2
    assert float(again.mortar_weight.intercept) == float(case.mortar_weight.intercept)
    empty = case_from_dict(data(mortar_weight={}))
    assert float(empty.mortar_weight.slope) == pytest.approx(HAND_SLOPE, rel=1e-14)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"slope": -0.1}, "mortar_weight.slope: must be >= 0, got -0.1"),
        ({"intercept": "heavy"}, "mortar_weight.intercept: expected a number"),
        ({"intercpt": 1.0}, "mortar_weight: unknown key 'intercpt'"),
        ({"slope": float("inf")}, "mortar_weight.slope: must be finite"),
    ],
)
def test_mortar_weight_table_validated(table, message):
    with pytest.raises(CaseError) as error:
        case_from_dict(data(mortar_weight=table))
    assert message in str(error.value)
