"""Case files: the default case, round trips, and every validation rule."""

import copy
import dataclasses
import math
import re
import tomllib

import jax
import numpy as np
import pytest
from helpers import delete_path, set_path, without_type_checks

import deployjax  # noqa: F401  (enables float64)
import deployjax as dj
from deployjax import (
    STANDARD_GRAVITY,
    SYSTEMS,
    Case,
    CaseError,
    ConstantAtmosphere,
    Constraints,
    Drogue,
    MarsAtmosphere,
    Mortar,
    Rocket,
    Section,
    Simulation,
    US1976Atmosphere,
    case_from_dict,
    case_to_dict,
    default_case,
    default_case_text,
    dumps_case,
    load_case,
    loads_case,
    save_case,
)
from deployjax.internal import (
    ATMOSPHERE_MODELS,
    ATMOSPHERES,
    DEFAULT_CASE_FILE,
    SECTION_KEYS,
    TABLES,
    TOP_LEVEL_KEYS,
)

DEFAULT_TEXT = default_case_text()

#: The default case, as ``case_to_dict`` gives it (the simulation's optional keys
#: filled in with their defaults).
EXPECTED_DEFAULT = {
    "name": (
        "default: the report's example, a 38 m/s mortar that leaves the lines slack "
        "(the trade fixes it)"
    ),
    "planet": {"gravity": 9.80665},
    "atmosphere": {"model": "constant", "density": 0.0040, "pressure": 287.0},
    "flight": {"velocity": 450.0, "altitude": 40000.0, "flight_path_angle": 0.0},
    "vehicle": {"mass": 800.0, "drag_area": 26.6},
    "parachute": {
        "sections": [
            {
                "name": "suspension lines",
                "length": 30.0,
                "mass": 5.0,
                "friction": 30.0,
                "pressure_parameter": 0.05,
            },
            {
                "name": "canopy",
                "length": 12.0,
                "mass": 22.0,
                "friction": 60.0,
                "pressure_parameter": 0.10,
            },
        ]
    },
    "bag": {
        "mass": 3.0,
        "drag_area": 0.20,
        "area": 0.20,
        "wake_factor": 0.3,
        "attached": True,
    },
    "deployment": {"system": "mortar"},
    "mortar": {"ejection_velocity": 38.0, "stroke": 0.6, "bore_area": 0.07},
    "drogue": {
        "drag_area": 2.0,
        "wake_factor": 0.6,
        "mass": 1.0,
        "initial_rate": 5.0,
    },
    "rocket": {
        "total_impulse": 1500.0,
        "thrust": 3000.0,
        "specific_impulse": 200.0,
        "mass_fraction": 0.5,
        "drag_area": 0.01,
        "wake_factor": 0.5,
        "initial_rate": 0.0,
    },
    "constraints": {
        "min_tension": 0.0,
        "max_deployment_time": 2.0,
        "max_reaction_load": 20000.0,
        "max_snatch_load": 10000.0,
        "max_opening_load": 40000.0,
    },
    "simulation": {"time_limit": 20.0, "rtol": 1e-8, "atol": 1e-8, "max_steps": 1024},
    "optimize": {"structure_weight_per_reaction_load": 0.001},
    "snatch": {"stiffness": 2.0e5, "elastic_length": 30.0, "damping_ratio": 0.0},
    "inflation": {
        "nominal_diameter": 12.0,
        "drag_coefficient": 0.5,
        "fill_constant": 8.2,
        "fill_exponent": 2.0,
        "added_mass_coefficient": 1.67,
        "initial_drag_area": 0.0,
    },
}


# --------------------------------------------------------------------------------------
# Helpers: edit a case dictionary by path (helpers.set_path, helpers.delete_path).
# --------------------------------------------------------------------------------------


def default_dict():
    return tomllib.loads(DEFAULT_TEXT)


def edited(**changes):
    """The default dictionary with ``path=value`` changes (``...``: delete)."""
    data = default_dict()
    for path, value in changes.items():
        path = path.replace("__", ".")
        if value is ...:
            delete_path(data, path)
        else:
            set_path(data, path, value)
    return data


def assert_cases_equal(a, b):
    assert jax.tree_util.tree_structure(a) == jax.tree_util.tree_structure(b)
    for x, y in zip(
        jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True
    ):
        np.testing.assert_array_equal(x, y)
        assert x.dtype == y.dtype


def expect_error(data, message, *, system=None):
    with pytest.raises(CaseError) as info:
        case_from_dict(data, system=system)
    assert message in str(info.value), str(info.value)
    return info.value


# --------------------------------------------------------------------------------------
# The default case.
# --------------------------------------------------------------------------------------


def test_default_case_values():
    case = default_case()
    assert isinstance(case, Case)
    assert case_to_dict(case) == EXPECTED_DEFAULT
    assert case.name == EXPECTED_DEFAULT["name"]
    assert case.deployment.system == "mortar"
    assert isinstance(case.system, Mortar)
    assert isinstance(case.atmosphere, ConstantAtmosphere)
    assert isinstance(case.drogue, Drogue) and isinstance(case.rocket, Rocket)
    assert [s.name for s in case.parachute.sections] == ["suspension lines", "canopy"]
    assert float(case.parachute.sections[1].mass) == 22.0
    assert float(case.atmosphere.density) == 0.004
    assert float(case.simulation.time_limit) == 20.0
    assert case.simulation.rtol == 1e-8 and case.simulation.atol == 1e-8
    assert case.simulation.max_steps == 1024


def test_default_case_leaves_are_float64_arrays():
    for leaf in jax.tree_util.tree_leaves(default_case()):
        assert isinstance(leaf, jax.Array)
        assert leaf.dtype == np.float64
        assert leaf.shape == ()


def test_default_case_text_is_the_packaged_file():
    assert DEFAULT_CASE_FILE.name == "default.toml"
    assert DEFAULT_CASE_FILE.read_text(encoding="utf-8") == DEFAULT_TEXT
    assert "# eta" in DEFAULT_TEXT  # comments kept
    assert "[simulation]                 # optional" in DEFAULT_TEXT
    for key in ("rtol", "atol", "max_steps"):  # optional, not in the default file
        assert key not in DEFAULT_TEXT
    assert DEFAULT_TEXT.startswith(
        "name = \"default: the report's example, a 38 m/s mortar"
    )


@pytest.mark.parametrize("system", sorted(SYSTEMS))
def test_default_case_system_override(system):
    case = default_case(system)
    assert case.deployment.system == system
    assert isinstance(case.system, SYSTEMS[system])
    assert isinstance(getattr(case, system), SYSTEMS[system])


def test_schema_matches_the_modules():
    """Every table's keys are exactly its module's fields."""

    def init_fields(cls):
        return {f.name for f in dataclasses.fields(cls) if f.init}

    for name, table in TABLES.items():
        assert set(table.keys) == init_fields(table.module), name
        assert name in TOP_LEVEL_KEYS
    assert set(SECTION_KEYS) == init_fields(Section)
    assert set(ATMOSPHERE_MODELS) == set(ATMOSPHERES)
    for model, spec in ATMOSPHERE_MODELS.items():
        assert set(spec.keys) == init_fields(ATMOSPHERES[model]), model
    assert set(SYSTEMS) <= set(TABLES)
    assert {f.name for f in dataclasses.fields(Case)} == set(TOP_LEVEL_KEYS)


# --------------------------------------------------------------------------------------
# Round trips, files, defaults.
# --------------------------------------------------------------------------------------


def test_round_trip_dict():
    case = default_case()
    assert_cases_equal(case_from_dict(case_to_dict(case)), case)


def test_round_trip_text():
    case = default_case("rocket")
    text = dumps_case(case)
    again = loads_case(text)
    assert_cases_equal(again, case)
    assert again.name == case.name
    assert again.deployment.system == "rocket"
    assert dumps_case(again) == text


def test_round_trip_file(tmp_path):
    case = case_from_dict(
        edited(
            simulation__rtol=1e-6,
            simulation__max_steps=4096,
            name='quotes " and \\ backslash\tand ünïcode',
            drogue=...,
        )
    )
    path = tmp_path / "saved.toml"
    save_case(case, path)
    again = load_case(path)
    assert_cases_equal(again, case)
    assert again.name == case.name
    assert again.drogue is None
    assert again.simulation.rtol == 1e-6 and again.simulation.max_steps == 4096


def test_round_trip_us1976():
    data = edited(atmosphere={"model": "us1976"}, flight__altitude=30000)
    case = case_from_dict(data)
    assert isinstance(case.atmosphere, US1976Atmosphere)
    assert case_to_dict(case)["atmosphere"] == {"model": "us1976"}
    assert_cases_equal(loads_case(dumps_case(case)), case)


def test_dumps_case_is_the_dict_as_toml(default_dict):
    # The written text is exactly case_to_dict's tables, for every kind of table:
    # arrays of tables ([[parachute.sections]], [[optimize.variables]],
    # [[dispersions]], whether written as [[...]] or inline), strings that need
    # escapes, ints and floats; writing what was read gives the same text again.
    default_dict["name"] = 'quotes " and \\ backslash\tand ünïcode'
    default_dict["optimize"] = {
        "structure_weight_per_reaction_load": 0.002,
        "variables": [{"parameter": "vehicle.mass", "low": 100.0, "high": 2000.0}],
    }
    default_dict["dispersions"] = [
        {"parameter": "bag.mass", "distribution": "lognormal", "relative_std": 0.1},
        {
            "parameter": "parachute.sections[1].friction",
            "distribution": "uniform",
            "low": 50.0,
            "high": 70.0,
        },
    ]
    for case in (default_case(), case_from_dict(default_dict)):
        text = dumps_case(case)
        assert tomllib.loads(text) == case_to_dict(case)
        assert dumps_case(loads_case(text)) == text


def test_load_case_file(tmp_path):
    path = tmp_path / "my_case.toml"
    path.write_text(DEFAULT_TEXT, encoding="utf-8")
    assert_cases_equal(load_case(path), default_case())
    assert_cases_equal(load_case(str(path), system="drogue"), default_case("drogue"))


def test_name_defaults_to_file_stem(tmp_path):
    path = tmp_path / "my_case.toml"
    path.write_text(DEFAULT_TEXT.split("\n", 1)[1], encoding="utf-8")
    assert load_case(path).name == "my_case"
    data = edited(name=...)
    assert case_from_dict(data, source="runs/other.toml").name == "other"
    assert case_from_dict(data).name == "case"


def test_optional_tables_and_keys_take_defaults():
    data = edited(
        planet=...,
        constraints=...,
        simulation=...,
        flight__flight_path_angle=...,
        drogue=...,
        rocket=...,
    )
    case = case_from_dict(data)
    assert float(case.planet.gravity) == STANDARD_GRAVITY
    assert float(case.flight.flight_path_angle) == 0.0
    assert_cases_equal(case.constraints, Constraints())
    assert_cases_equal(case.simulation, Simulation())
    assert case.simulation.max_steps == 1024
    assert case.drogue is None and case.rocket is None
    # Empty optional tables and partially filled ones work too.
    case = case_from_dict(edited(planet={}, simulation={"atol": 1e-10}, constraints={}))
    assert case.simulation.atol == 1e-10 and case.simulation.rtol == 1e-8
    assert float(case.simulation.time_limit) == 20.0


def test_simulation_optional_keys():
    case = case_from_dict(
        edited(
            simulation={"time_limit": 5, "rtol": 1e-6, "atol": 1e-9, "max_steps": 10}
        )
    )
    assert float(case.simulation.time_limit) == 5.0
    assert float(case.simulation.rtol) == 1e-6
    assert case.simulation.atol == 1e-9
    assert (
        isinstance(case.simulation.max_steps, int) and case.simulation.max_steps == 10
    )


def test_ints_are_fine_for_floats():
    case = case_from_dict(edited(vehicle__mass=800, flight__altitude=0))
    assert case.vehicle.mass.dtype == np.float64
    assert float(case.vehicle.mass) == 800.0


def test_section_names_default():
    data = edited()
    for section in data["parachute"]["sections"]:
        del section["name"]
    case = case_from_dict(data)
    assert [s.name for s in case.parachute.sections] == ["section 0", "section 1"]


def test_one_section_is_enough():
    data = edited()
    data["parachute"]["sections"] = data["parachute"]["sections"][:1]
    assert len(case_from_dict(data).parachute.sections) == 1


def test_atmosphere_models():
    case = case_from_dict(edited(atmosphere={"model": "mars"}, flight__altitude=-3000))
    assert isinstance(case.atmosphere, MarsAtmosphere)
    case = case_from_dict(
        edited(atmosphere={"model": "us1976"}, flight__altitude=86000)
    )
    assert isinstance(case.atmosphere, US1976Atmosphere)


def test_inactive_system_tables_are_optional():
    case = case_from_dict(edited(drogue=..., rocket=...))
    assert case.drogue is None and case.rocket is None
    case = case_from_dict(edited(mortar=..., rocket=..., deployment__system="drogue"))
    assert case.mortar is None and isinstance(case.system, Drogue)


def test_system_override():
    case = case_from_dict(edited(), system="rocket")
    assert case.deployment.system == "rocket"
    assert isinstance(case.system, Rocket)
    case = loads_case(DEFAULT_TEXT, system="drogue")
    assert isinstance(case.system, Drogue)
    # The override needs no table for the file's own system.
    case = case_from_dict(edited(mortar=...), system="drogue")
    assert case.mortar is None


def test_input_dict_is_not_modified():
    data = edited()
    before = copy.deepcopy(data)
    case_from_dict(data, system="rocket")
    assert data == before


# --------------------------------------------------------------------------------------
# Errors.
# --------------------------------------------------------------------------------------

BAD_DICTS = {
    # unknown keys
    "unknown key": (
        edited(vehicle__mas=800.0),
        "vehicle: unknown key 'mas' (did you mean 'mass'?)",
    ),
    "unknown top-level table": (
        edited(vehicel={"mass": 1.0}),
        "unknown top-level key 'vehicel'",
    ),
    "unknown top-level key": (edited(title="x"), "unknown top-level key 'title'"),
    "unknown section key": (
        edited(parachute__sections__1__colour="red"),
        "parachute.sections[1]: unknown key 'colour'",
    ),
    "unknown parachute key": (
        edited(parachute__canopy={}),
        "parachute: unknown key 'canopy'",
    ),
    "unknown atmosphere key": (
        edited(atmosphere__temperature=200.0),
        "atmosphere: unknown key 'temperature'",
    ),
    "unknown simulation key": (
        edited(simulation__method="rk4"),
        "simulation: unknown key 'method'",
    ),
    "unknown key in inactive system": (
        edited(rocket__burn_time=1.0),
        "rocket: unknown key 'burn_time'",
    ),
    "unknown planet key": (
        edited(planet__radius=6.4e6),
        "planet: unknown key 'radius'",
    ),
    "unknown constraints key": (
        edited(constraints__max_load=1.0),
        "constraints: unknown key 'max_load'",
    ),
    # missing keys and tables
    "missing mortar.stroke": (
        edited(mortar__stroke=...),
        "mortar: missing required key 'stroke'",
    ),
    "missing vehicle.mass": (
        edited(vehicle__mass=...),
        "vehicle: missing required key 'mass'",
    ),
    "missing vehicle.drag_area": (
        edited(vehicle__drag_area=...),
        "vehicle: missing required key 'drag_area'",
    ),
    "missing flight.velocity": (
        edited(flight__velocity=...),
        "flight: missing required key 'velocity'",
    ),
    "missing flight.altitude": (
        edited(flight__altitude=...),
        "flight: missing required key 'altitude'",
    ),
    "missing section mass": (
        edited(parachute__sections__1__mass=...),
        "parachute.sections[1]: missing required key 'mass'",
    ),
    "missing section friction": (
        edited(parachute__sections__0__friction=...),
        "parachute.sections[0]: missing required key 'friction'",
    ),
    "missing bag.area": (edited(bag__area=...), "bag: missing required key 'area'"),
    "missing bag.wake_factor": (
        edited(bag__wake_factor=...),
        "bag: missing required key 'wake_factor'",
    ),
    "missing deployment.system": (
        edited(deployment__system=...),
        "deployment: missing required key 'system'",
    ),
    "missing atmosphere.model": (
        edited(atmosphere__model=...),
        "atmosphere: missing required key 'model'",
    ),
    "missing atmosphere.density": (
        edited(atmosphere__density=...),
        "atmosphere: missing required key 'density'",
    ),
    "missing drogue.mass (inactive)": (
        edited(drogue__mass=...),
        "drogue: missing required key 'mass'",
    ),
    "missing rocket.thrust (inactive)": (
        edited(rocket__thrust=...),
        "rocket: missing required key 'thrust'",
    ),
    "missing parachute.sections": (
        edited(parachute={}),
        "parachute: missing required key 'sections'",
    ),
    "missing table flight": (edited(flight=...), "flight: missing required table"),
    "missing table vehicle": (edited(vehicle=...), "vehicle: missing required table"),
    "missing table bag": (edited(bag=...), "bag: missing required table"),
    "missing table atmosphere": (
        edited(atmosphere=...),
        "atmosphere: missing required table",
    ),
    "missing table parachute": (
        edited(parachute=...),
        "parachute: missing required table",
    ),
    "missing table deployment": (
        edited(deployment=...),
        "deployment: missing required table",
    ),
    "missing system table": (
        edited(mortar=...),
        'mortar: missing required table (deployment.system is "mortar")',
    ),
    "missing system table (drogue)": (
        edited(drogue=..., deployment__system="drogue"),
        "drogue: missing required table",
    ),
    # wrong types
    "string for a number": (
        edited(flight__velocity="fast"),
        'flight.velocity: expected a number, got string "fast"',
    ),
    "bool for a number": (
        edited(vehicle__mass=True),
        "vehicle.mass: expected a number, got boolean true",
    ),
    "false for a number": (
        edited(parachute__sections__0__friction=False),
        "parachute.sections[0].friction: expected a number, got boolean false",
    ),
    "table for a number": (
        edited(bag__mass={"value": 3.0}),
        "bag.mass: expected a number, got a table",
    ),
    "array for a number": (
        edited(mortar__stroke=[0.6]),
        "mortar.stroke: expected a number, got an array",
    ),
    "number for a table": (
        edited(vehicle=3),
        "vehicle: expected a table, got number 3",
    ),
    "string for the atmosphere": (
        edited(atmosphere="constant"),
        'atmosphere: expected a table, got string "constant"',
    ),
    "number for the name": (edited(name=3), "name: expected a string, got number 3"),
    "number for a section name": (
        edited(parachute__sections__1__name=2),
        "parachute.sections[1].name: expected a string, got number 2",
    ),
    "number for the model": (
        edited(atmosphere__model=1),
        "atmosphere.model: expected a string, got number 1",
    ),
    "bool for the system": (
        edited(deployment__system=True),
        "deployment.system: expected a string, got boolean true",
    ),
    "float max_steps": (
        edited(simulation__max_steps=1024.5),
        "simulation.max_steps: expected an integer, got number 1024.5",
    ),
    "integral float max_steps": (
        edited(simulation__max_steps=1024.0),
        "simulation.max_steps: expected an integer",
    ),
    "bool max_steps": (
        edited(simulation__max_steps=True),
        "simulation.max_steps: expected an integer, got boolean true",
    ),
    "string rtol": (
        edited(simulation__rtol="1e-8"),
        'simulation.rtol: expected a number, got string "1e-8"',
    ),
    "sections as a table": (
        edited(parachute__sections={"name": "canopy"}),
        "parachute.sections: expected an array of tables",
    ),
    "sections of numbers": (
        edited(parachute__sections=[1.0, 2.0]),
        "parachute.sections: expected an array of tables",
    ),
    "no sections": (
        edited(parachute__sections=[]),
        "parachute.sections: a parachute needs at least one section",
    ),
    # names and choices
    "bad model name": (
        edited(atmosphere__model="exponential"),
        'atmosphere.model: must be one of "constant", "us1976", "mars", got "exponential"',
    ),
    "bad system name": (
        edited(deployment__system="catapult"),
        'deployment.system: must be one of "mortar", "drogue", "rocket", got "catapult"',
    ),
    "duplicate section names": (
        edited(parachute__sections__1__name="suspension lines"),
        'parachute.sections[1].name: duplicate section name "suspension lines" (also parachute.sections[0])',
    ),
    # atmosphere models
    "density for us1976": (
        edited(atmosphere__model="us1976"),
        "atmosphere: key 'density' is not used by model \"us1976\"",
    ),
    "pressure for mars": (
        edited(atmosphere={"model": "mars", "pressure": 600.0}),
        "atmosphere: key 'pressure' is not used by model \"mars\"",
    ),
    "us1976 too high": (
        edited(atmosphere={"model": "us1976"}, flight__altitude=90000.0),
        'flight.altitude: must be in [0, 86000] for atmosphere model "us1976", got 90000.0',
    ),
    "us1976 below ground": (
        edited(atmosphere={"model": "us1976"}, flight__altitude=-10.0),
        "flight.altitude: must be in [0, 86000]",
    ),
    "mars infinite altitude": (
        edited(atmosphere={"model": "mars"}, flight__altitude=math.inf),
        "flight.altitude: must be finite, got inf",
    ),
}


@pytest.mark.parametrize("name", list(BAD_DICTS))
def test_bad_case_dicts(name):
    data, message = BAD_DICTS[name]
    error = expect_error(data, message)
    assert isinstance(error, ValueError)


def test_a_case_that_is_not_a_table_is_refused():
    # What the annotation (a Mapping) rules out, refused by case_from_dict itself:
    # the session's runtime type checks are off for the call.
    with without_type_checks():
        error = expect_error([1, 2], "a case must be a table")
    assert isinstance(error, ValueError)


#: (path, a bad value, the expected message tail). Each physical range rule.
RANGE_RULES = [
    ("planet.gravity", -9.8, "must be >= 0, got -9.8"),
    ("atmosphere.density", -0.001, "must be >= 0, got -0.001"),
    ("atmosphere.pressure", -1, "must be >= 0, got -1.0"),
    ("flight.velocity", 0.0, "must be > 0, got 0.0"),
    ("flight.velocity", -450.0, "must be > 0, got -450.0"),
    ("flight.flight_path_angle", 90.5, "must be in [-90, 90], got 90.5"),
    ("flight.flight_path_angle", -91, "must be in [-90, 90], got -91.0"),
    ("vehicle.mass", 0.0, "must be > 0, got 0.0"),
    ("vehicle.drag_area", -1.0, "must be >= 0, got -1.0"),
    ("parachute.sections[0].length", 0.0, "must be > 0, got 0.0"),
    ("parachute.sections[1].mass", -2.0, "must be > 0, got -2.0"),
    ("parachute.sections[1].friction", -1.0, "must be >= 0, got -1.0"),
    ("parachute.sections[0].pressure_parameter", -0.1, "must be >= 0, got -0.1"),
    ("bag.mass", 0.0, "must be > 0, got 0.0"),
    ("bag.drag_area", -0.2, "must be >= 0, got -0.2"),
    ("bag.area", -0.2, "must be >= 0, got -0.2"),
    ("bag.wake_factor", 1.6, "must be in [0, 1.5], got 1.6"),
    ("bag.wake_factor", -0.1, "must be in [0, 1.5], got -0.1"),
    ("mortar.ejection_velocity", -1.0, "must be >= 0, got -1.0"),
    ("mortar.stroke", 0.0, "must be > 0, got 0.0"),
    ("mortar.bore_area", 0.0, "must be > 0, got 0.0"),
    ("drogue.drag_area", -2.0, "must be >= 0, got -2.0"),
    ("drogue.wake_factor", 2.0, "must be in [0, 1.5], got 2.0"),
    ("drogue.mass", 0.0, "must be > 0, got 0.0"),
    ("drogue.initial_rate", -5.0, "must be >= 0, got -5.0"),
    ("rocket.total_impulse", 0.0, "must be > 0, got 0.0"),
    ("rocket.thrust", -3000.0, "must be > 0, got -3000.0"),
    ("rocket.specific_impulse", 0.0, "must be > 0, got 0.0"),
    ("rocket.mass_fraction", 0.0, "must be in (0, 1], got 0.0"),
    ("rocket.mass_fraction", 1.2, "must be in (0, 1], got 1.2"),
    ("rocket.drag_area", -0.01, "must be >= 0, got -0.01"),
    ("rocket.wake_factor", 1.51, "must be in [0, 1.5], got 1.51"),
    ("rocket.initial_rate", -1.0, "must be >= 0, got -1.0"),
    ("constraints.max_deployment_time", 0.0, "must be > 0, got 0.0"),
    ("constraints.max_reaction_load", -1.0, "must be > 0, got -1.0"),
    ("simulation.time_limit", 0.0, "must be > 0, got 0.0"),
    # Tolerances where the integrator means what it says (issue 13, class 6): rtol = 1
    # printed a vehicle speeding up from 450 to 648 m/s.
    ("simulation.rtol", 0.0, "must be in [1e-14, 0.001], got 0.0"),
    ("simulation.rtol", 1.0, "must be in [1e-14, 0.001], got 1.0"),
    ("simulation.rtol", 2e-3, "must be in [1e-14, 0.001], got 0.002"),
    ("simulation.rtol", 1e-15, "must be in [1e-14, 0.001], got 1e-15"),
    ("simulation.atol", -1e-8, "must be in (0, 0.001], got -1e-08"),
    ("simulation.atol", 0.0, "must be in (0, 0.001], got 0.0"),
    ("simulation.atol", 0.01, "must be in (0, 0.001], got 0.01"),
    ("simulation.max_steps", 0, "must be in [1, 1e+06], got 0"),
    ("simulation.max_steps", 10**7, "must be in [1, 1e+06], got 10000000"),
]


@pytest.mark.parametrize(("path", "value", "message"), RANGE_RULES)
def test_range_rules(path, value, message):
    data = default_dict()
    set_path(data, path, value)
    expect_error(data, f"{path}: {message}")


#: Values on the edge of a range, or anywhere for unbounded keys: all accepted.
GOOD_VALUES = [
    ("planet.gravity", 0.0),
    ("atmosphere.density", 0.0),
    ("atmosphere.pressure", 0),
    ("flight.flight_path_angle", 90.0),
    ("flight.flight_path_angle", -90),
    ("flight.altitude", -400.0),  # constant atmosphere: any finite altitude
    ("vehicle.drag_area", 0.0),
    ("parachute.sections[0].friction", 0.0),
    ("parachute.sections[0].pressure_parameter", 0.0),
    ("bag.drag_area", 0.0),
    ("bag.area", 0.0),
    ("bag.wake_factor", 0.0),
    ("bag.wake_factor", 1.5),
    ("mortar.ejection_velocity", 0.0),
    ("drogue.initial_rate", 0.0),
    ("rocket.mass_fraction", 1.0),
    ("rocket.mass_fraction", 1e-6),
    ("constraints.min_tension", -500.0),
    ("constraints.min_tension", 1e4),
    ("simulation.max_steps", 1),
    ("simulation.max_steps", 10**6),
    ("simulation.rtol", 1e-14),
    ("simulation.rtol", 1e-3),
    ("simulation.atol", 1e-3),
    ("simulation.atol", 1e-300),
]


@pytest.mark.parametrize(("path", "value"), GOOD_VALUES)
def test_edge_values_are_accepted(path, value):
    data = default_dict()
    set_path(data, path, value)
    case_from_dict(data)


#: Edits of the default file's text: TOML's nan and inf literals.
NON_FINITE = [
    ("mass = 800.0 ", "mass = nan ", "vehicle.mass: must be finite, got nan"),
    ("velocity = 450.0", "velocity = inf", "flight.velocity: must be finite, got inf"),
    (
        "altitude = 40000.0",
        "altitude = -inf",
        "flight.altitude: must be finite, got -inf",
    ),
    (
        "min_tension = 0.0",
        "min_tension = nan",
        "constraints.min_tension: must be finite, got nan",
    ),
    (
        "density = 0.0040",
        "density = +inf",
        "atmosphere.density: must be finite, got inf",
    ),
    (
        "length = 12.0",
        "length = nan",
        "parachute.sections[1].length: must be finite, got nan",
    ),
    (
        "time_limit = 20.0",
        "time_limit = inf",
        "simulation.time_limit: must be finite, got inf",
    ),
    ("thrust = 3000.0", "thrust = nan", "rocket.thrust: must be finite, got nan"),
    (
        "stroke = 0.6",
        "stroke = 1" + "0" * 400,
        "mortar.stroke: must be finite, got inf",
    ),
]


@pytest.mark.parametrize(("old", "new", "message"), NON_FINITE)
def test_non_finite_numbers(old, new, message):
    assert DEFAULT_TEXT.count(old) == 1
    with pytest.raises(CaseError) as info:
        loads_case(DEFAULT_TEXT.replace(old, new))
    assert str(info.value) == message


def test_message_format_is_path_colon_problem():
    data = edited(parachute__sections__1__mass=-2.0)
    with pytest.raises(CaseError) as info:
        case_from_dict(data)
    assert str(info.value) == "parachute.sections[1].mass: must be > 0, got -2.0"
    assert info.value.path == "parachute.sections[1].mass"
    assert info.value.problem == "must be > 0, got -2.0"
    assert info.value.source is None


def test_system_override_needs_its_table():
    expect_error(
        edited(rocket=...),
        'rocket: missing required table (the system argument selects "rocket")',
        system="rocket",
    )
    # A file whose own system's table is present but not the override's.
    text = (
        DEFAULT_TEXT.split("[rocket]")[0]
        + "[constraints]"
        + DEFAULT_TEXT.split("[constraints]")[1]
    )
    assert loads_case(text).rocket is None
    with pytest.raises(CaseError, match="rocket: missing required table"):
        loads_case(text, system="rocket")


def test_bad_system_override():
    expect_error(
        edited(),
        'deployment.system: must be one of "mortar", "drogue", "rocket", got string "catapult" (the system argument)',
        system="catapult",
    )
    with pytest.raises(CaseError):
        default_case("parachute")


def test_inactive_system_table_is_validated():
    expect_error(
        edited(rocket__mass_fraction=0.0), "rocket.mass_fraction: must be in (0, 1]"
    )
    expect_error(edited(drogue__mass=-1.0), "drogue.mass: must be > 0", system="mortar")


def test_load_case_errors_name_the_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(
        DEFAULT_TEXT.replace("mass = 22.0", "mass = -2.0"), encoding="utf-8"
    )
    with pytest.raises(CaseError) as info:
        load_case(path)
    assert (
        str(info.value) == f"{path}: parachute.sections[1].mass: must be > 0, got -2.0"
    )
    assert info.value.source == str(path)


def test_loads_case_with_source_prefixes_messages():
    with pytest.raises(CaseError) as info:
        loads_case(DEFAULT_TEXT.replace("stroke = 0.6", "strok = 0.6"), source="x.toml")
    assert (
        str(info.value)
        == "x.toml: mortar: unknown key 'strok' (did you mean 'stroke'?)"
    )


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.toml"
    with pytest.raises(CaseError) as info:
        load_case(path)
    assert str(path) in str(info.value)
    assert "no such case file" in str(info.value)
    with pytest.raises(CaseError, match="directory"):
        load_case(tmp_path)


@pytest.mark.parametrize(
    "text",
    [
        DEFAULT_TEXT.replace("mass = 800.0", "mass = "),
        DEFAULT_TEXT.replace("[vehicle]", "[vehicle"),
        DEFAULT_TEXT + "\n[vehicle]\nmass = 1.0\n",  # a table defined twice
        'name = "unterminated\n',
    ],
)
def test_toml_syntax_errors(tmp_path, text):
    with pytest.raises(CaseError, match="not valid TOML"):
        loads_case(text)
    path = tmp_path / "syntax.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(CaseError) as info:
        load_case(path)
    assert str(info.value).startswith(f"{path}: not valid TOML: ")


def test_not_utf8(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(DEFAULT_TEXT.replace("canopy", "canopée").encode("latin-1"))
    with pytest.raises(CaseError, match="UTF-8"):
        load_case(path)


# --------------------------------------------------------------------------------------
# The [optimize] table.
# --------------------------------------------------------------------------------------


def _with_variables(default_dict, *variables, **settings):
    default_dict["optimize"] = {**settings, "variables": list(variables)}
    return default_dict


def test_optimize_table_round_trip(default_dict, tmp_path):
    d = _with_variables(
        default_dict,
        {
            "parameter": "parachute.sections[0].pressure_parameter",
            "low": 0.01,
            "high": 0.2,
        },
        structure_weight_per_reaction_load=0.002,
    )
    case = dj.case_from_dict(d)
    assert float(case.optimize.structure_weight_per_reaction_load) == 0.002
    (variable,) = case.optimize.variables
    assert variable.parameter == "parachute.sections[0].pressure_parameter"
    assert (float(variable.low), float(variable.high)) == (0.01, 0.2)
    path = tmp_path / "case.toml"
    dj.save_case(case, path)
    again = dj.load_case(path)
    assert again.optimize.variables[0].parameter == variable.parameter
    assert float(again.optimize.variables[0].high) == 0.2
    # Absent table: the documented default allowance and no extra variables.
    del default_dict["optimize"]
    plain = dj.case_from_dict(default_dict)
    assert float(plain.optimize.structure_weight_per_reaction_load) == pytest.approx(
        dj.DEFAULT_STRUCTURE_WEIGHT_PER_REACTION_LOAD
    )
    assert plain.optimize.variables == ()


@pytest.mark.parametrize(
    ("variable", "where", "words"),
    [
        (
            {"parameter": "vehicle.mas", "low": 1, "high": 2},
            "variables[0].parameter",
            "vehicle.mass",
        ),
        (
            {"parameter": "constraints.min_tension", "low": 1, "high": 2},
            "variables[0].parameter",
            "cannot be a design variable",
        ),
        (
            {"parameter": "vehicle.mass", "low": 3, "high": 2},
            "variables[0].high",
            "must be > low",
        ),
        (
            {"parameter": "vehicle.mass", "low": -3, "high": 2},
            "variables[0].low",
            "must be > 0",
        ),
        (
            {"parameter": "bag.wake_factor", "low": 0.1, "high": 2.0},
            "variables[0].high",
            "in [0, 1.5]",
        ),
        (
            {"parameter": "vehicle.mass", "low": 1},
            "variables[0]",
            "missing required key 'high'",
        ),
        (
            {"parameter": "vehicle.mass", "low": 1, "high": 2, "step": 1},
            "variables[0]",
            "unknown key 'step'",
        ),
        (
            {"parameter": "vehicle.mass", "low": True, "high": 2},
            "variables[0].low",
            "expected a number",
        ),
    ],
)
def test_optimize_variable_errors_name_the_key(default_dict, variable, where, words):
    with pytest.raises(dj.CaseError) as error:
        dj.case_from_dict(_with_variables(default_dict, variable))
    assert str(error.value).startswith(f"optimize.{where}")
    assert words in str(error.value)


def test_optimize_duplicate_variable_and_bad_allowance(default_dict):
    v = {"parameter": "vehicle.mass", "low": 100.0, "high": 2000.0}
    with pytest.raises(
        dj.CaseError, match=r"optimize.variables\[1\].parameter: duplicate"
    ):
        dj.case_from_dict(_with_variables(default_dict, v, dict(v)))
    default_dict["optimize"] = {"structure_weight_per_reaction_load": -1.0}
    with pytest.raises(
        dj.CaseError, match="structure_weight_per_reaction_load: must be >= 0"
    ):
        dj.case_from_dict(default_dict)


# --------------------------------------------------------------------------------------
# [[dispersions]].
# --------------------------------------------------------------------------------------


def test_dispersions_load_and_round_trip(default_dict, tmp_path):
    default_dict["dispersions"] = [
        {
            "parameter": "mortar.ejection_velocity",
            "distribution": "normal",
            "relative_std": 0.05,
        },
        {
            "parameter": "parachute.sections[0].friction",
            "distribution": "uniform",
            "low": 20.0,
            "high": 40.0,
        },
        {"parameter": "bag.mass", "distribution": "lognormal", "relative_std": 0.1},
        {
            "parameter": "atmosphere.density",
            "distribution": "truncated_normal",
            "std": 4e-4,
            "low": 0.003,
            "high": 0.005,
        },
    ]
    case = dj.case_from_dict(default_dict)
    kinds = [type(d) for d in case.dispersions]
    assert kinds == [
        dj.NormalDispersion,
        dj.UniformDispersion,
        dj.LognormalDispersion,
        dj.TruncatedNormalDispersion,
    ]
    assert float(case.dispersions[0].std) == pytest.approx(0.05 * 38.0)  # relative
    path = tmp_path / "case.toml"
    dj.save_case(case, path)
    again = dj.load_case(path)
    assert [type(d) for d in again.dispersions] == kinds
    assert float(again.dispersions[3].high) == 0.005


@pytest.mark.parametrize(
    ("entry", "where", "words"),
    [
        (
            {"parameter": "vehicle.mas", "distribution": "normal", "std": 1.0},
            "dispersions[0].parameter",
            "vehicle.mass",
        ),
        (
            {
                "parameter": "constraints.min_tension",
                "distribution": "normal",
                "std": 1.0,
            },
            "dispersions[0].parameter",
            "cannot be dispersed",
        ),
        (
            {"parameter": "vehicle.mass", "distribution": "gamma", "std": 1.0},
            "dispersions[0].distribution",
            "must be one of",
        ),
        (
            {"parameter": "vehicle.mass", "distribution": "normal"},
            "dispersions[0]",
            "exactly one of 'std' and 'relative_std'",
        ),
        (
            {"parameter": "vehicle.mass", "distribution": "normal", "std": -1.0},
            "dispersions[0].std",
            "must be > 0",
        ),
        (
            {
                "parameter": "vehicle.mass",
                "distribution": "uniform",
                "low": 5.0,
                "high": 1.0,
            },
            "dispersions[0].high",
            "must be > low",
        ),
        (
            {
                "parameter": "vehicle.mass",
                "distribution": "uniform",
                "low": -5.0,
                "high": 1.0,
            },
            "dispersions[0].low",
            "the range of vehicle.mass",
        ),
        (
            {"parameter": "vehicle.mass", "distribution": "lognormal", "std": 1.0},
            "dispersions[0]",
            "not used by distribution",
        ),
        (
            {
                "parameter": "flight.flight_path_angle",
                "distribution": "lognormal",
                "relative_std": 0.1,
            },
            "dispersions[0].distribution",
            "nominal value > 0",
        ),
        (
            {
                "parameter": "bag.wake_factor",
                "distribution": "truncated_normal",
                "std": 0.1,
                "low": 2.0,
                "high": 3.0,
            },
            "dispersions[0]",
            "does not overlap",
        ),
    ],
)
def test_dispersion_errors_name_the_key(default_dict, entry, where, words):
    default_dict["dispersions"] = [entry]
    with pytest.raises(dj.CaseError) as error:
        dj.case_from_dict(default_dict)
    assert str(error.value).startswith(where), str(error.value)
    assert words in str(error.value)


def test_dispersion_duplicates_are_rejected(default_dict):
    entry = {"parameter": "vehicle.mass", "distribution": "normal", "std": 1.0}
    default_dict["dispersions"] = [entry, dict(entry)]
    with pytest.raises(
        dj.CaseError, match=r"dispersions\[1\].parameter: .* already dispersed"
    ):
        dj.case_from_dict(default_dict)


def test_simulation_settings_checked_in_python_too():
    # The same ranges hold for a Simulation built in Python, not from a file.
    for settings, message in (
        ({"rtol": 1.0}, "simulation.rtol must be in [1e-14, 0.001]"),
        ({"atol": 0.0}, "simulation.atol must be in (0, 0.001]"),
        ({"max_steps": 0}, "simulation.max_steps must be in [1, 1e+06]"),
    ):
        with pytest.raises(ValueError, match=re.escape(message)):
            Simulation(**settings)
    Simulation(rtol=1e-3, atol=1e-3, max_steps=1)
    Simulation(rtol=np.array([1e-8, 1e-6]))  # a batch of settings: each checked
    with pytest.raises(ValueError, match="simulation.rtol"):
        Simulation(rtol=np.array([1e-8, 1.0]))
