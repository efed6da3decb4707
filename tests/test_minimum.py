"""Exact minimum designs (optimize.minimum_design): the root of the binding
constraint against an independent scipy root of the scipy reference model, and its
implicit-function-theorem sensitivities against re-solved minima."""

import json

import numpy as np
import pytest
from helpers import parameter_difference, run_deployjax
from reference import reference_simulate
from scipy.optimize import brentq

import deployjax as dj
from optimize import minimum_design


def _reference_minimum(d, system, path, margin, low, high):
    table, key = path.split(".")

    def f(value):
        d[table][key] = value
        return margin(reference_simulate(d, system))

    return brentq(f, low, high, xtol=1e-12, rtol=1e-12)


def test_mortar_required_ejection_velocity(default_dict):
    # The report's procedure: the smallest ejection velocity for which T_V >= 0
    # throughout. The default case's eq. (9) load then exceeds max_reaction_load.
    design = minimum_design(dj.case_from_dict(default_dict), sensitivities=False)
    expected = _reference_minimum(
        default_dict,
        "mortar",
        "mortar.ejection_velocity",
        lambda r: r["min_tension"],
        30.0,
        60.0,
    )
    assert design.binding == "min_tension"
    # Measured agreement 6.4e-9 (the engine's default tolerances, 1e-8, against the
    # reference's 1e-11): tolerance 5e-8, a factor of 8 (was 1e-6).
    assert design.value == pytest.approx(expected, rel=5e-8)
    assert abs(design.margins["min_tension"]) < 1e-4
    assert not design.feasible and design.violated == ("reaction_load",)
    # Just below the minimum the plain simulation has slack lines.
    case = dj.case_from_dict(default_dict)
    below = dj.simulate(
        dj.set_parameter(case, "mortar.ejection_velocity", design.value * (1 - 1e-4))
    )
    above = dj.simulate(
        dj.set_parameter(case, "mortar.ejection_velocity", design.value * (1 + 1e-4))
    )
    assert float(below.min_tension) < 0 < float(above.min_tension)


def test_mortar_feasible_with_a_stronger_vehicle(default_dict):
    default_dict["constraints"]["max_reaction_load"] = 60000.0
    design = minimum_design(dj.case_from_dict(default_dict), sensitivities=False)
    assert design.feasible and design.violated == ()
    assert design.margins["reaction_load"] > 0


def test_drogue_minimum_is_bound_by_deployment_time(default_dict):
    # The report: "In general, the limiting constraint for a drogue system is the
    # maximum allowed deployment time."
    design = minimum_design(dj.case_from_dict(default_dict), system="drogue")
    expected = _reference_minimum(
        default_dict,
        "drogue",
        "drogue.drag_area",
        lambda r: 2.0 - r["deployment_time"],
        3.0,
        6.0,
    )
    assert design.binding == "deployment_time" and design.feasible
    # Measured 8.8e-10: tolerance 1e-8, a factor of 11 (was 1e-6).
    assert design.value == pytest.approx(expected, rel=1e-8)


def _check_ift(case, variable, paths, rel=1e-6):
    """IFT sensitivities of the minimum against central differences (step 1e-4
    relative) of minima re-solved to 1e-12 (relative tolerance ``rel``; the
    differences' own error is ~1e-8, measured with steps of 1e-4 and 1e-5)."""
    design = minimum_design(case, variable=variable)

    def value(moved):
        return minimum_design(
            moved, variable=variable, sensitivities=False, xtol=1e-12
        ).value

    for path in paths:
        step = 1e-4 * (abs(float(dj.get_parameter(case, path))) or 1.0)
        fd = parameter_difference(value, case, path, step)
        assert design.sensitivities[path] == pytest.approx(fd, rel=rel), path
    return design


def test_sensitivities_match_re_solved_minima(default_dict):
    case = dj.case_from_dict(default_dict, system="drogue")
    design = _check_ift(
        case,
        None,
        ("vehicle.mass", "constraints.max_deployment_time", "bag.wake_factor"),
    )
    assert design.binding == "deployment_time"


def test_min_tension_sensitivities_match_re_solved_minima(default_dict):
    # The mortar's minimum is bound by min_tension: the other IFT branch. The
    # requirement's value is 0, so its step is 1e-4 N absolute and its difference
    # the noisiest (measured 5.7e-7; the others 1.3e-7 at most).
    case = dj.case_from_dict(default_dict)
    design = _check_ift(
        case,
        None,
        ("vehicle.mass", "constraints.min_tension", "parachute.sections[0].friction"),
        rel=3e-6,
    )
    assert design.binding == "min_tension"


def test_rocket_minimum_and_lower_bound(default_dict):
    case = dj.case_from_dict(default_dict, system="rocket")
    design = minimum_design(case, sensitivities=False)
    assert design.feasible
    assert design.binding in ("min_tension", "full_stretch", "deployment_time")
    margin = design.margins[design.binding]
    assert abs(margin) < 1e-6 * max(1.0, abs(margin)) + 1e-6
    # The independent model's root of the same margin (as for the mortar and the
    # drogue): the smallest total impulse whose run meets the binding constraint.
    reference_margin = {
        "min_tension": lambda r: r["min_tension"],
        "deployment_time": lambda r: 2.0 - r["deployment_time"],
        "full_stretch": lambda r: (
            r["rate_at_end"]
            if r["status"] == "full_stretch"
            else r["deployed_length"] - 42.0
        ),
    }[design.binding]
    expected = _reference_minimum(
        default_dict,
        "rocket",
        "rocket.total_impulse",
        reference_margin,
        0.9 * design.value,
        1.1 * design.value,
    )
    # Measured 5.9e-10 (min_tension binds): tolerance 1e-8, a factor of 17.
    assert design.value == pytest.approx(expected, rel=1e-8)
    # Starting the search above the minimum: the lower bound already meets everything.
    high = minimum_design(case, bounds=(design.value * 1.5, 1e5), sensitivities=False)
    assert high.binding == "lower_bound" and high.value == pytest.approx(
        design.value * 1.5
    )


def test_bad_variable_and_bounds(default_dict):
    case = dj.case_from_dict(default_dict)
    with pytest.raises(dj.CaseError, match="vehicle.mas"):
        minimum_design(case, variable="vehicle.mas")
    with pytest.raises(dj.CaseError, match="must be > low"):
        minimum_design(case, bounds=(10.0, 5.0))
    # The grid's documented range, 4 to 10^4 points (the command line's --grid):
    # each end refused one beyond.
    for grid in (3, 10001):
        with pytest.raises(ValueError, match=r"grid: must be in \[4, 10000\]"):
            minimum_design(case, grid=grid)


@pytest.mark.parametrize(
    ("variable", "bounds", "path", "problem"),
    [
        # What [[optimize.variables]] refuses, minimum refuses too.
        ("simulation.rtol", None, "variable.parameter", "settings, not design"),
        ("constraints.min_tension", None, "variable.parameter", "settings"),
        (
            "optimize.structure_weight_per_reaction_load",
            None,
            "variable.parameter",
            "settings",
        ),
        ("vehicle.mas", None, "variable.parameter", "close matches: vehicle.mass"),
        # Another system's table: the mortar's run never reads it.
        ("drogue.drag_area", None, "variable.parameter", "not read by the mortar"),
        # Bounds outside the parameter's physical range, or not numbers.
        ("bag.wake_factor", (0.1, 2.0), "variable.high", "in [0, 1.5]"),
        ("mortar.ejection_velocity", (-1.0, 50.0), "variable.low", ">= 0"),
        ("mortar.ejection_velocity", (float("nan"), 50.0), "variable.low", "finite"),
        ("mortar.ejection_velocity", (1.0, float("inf")), "variable.high", "finite"),
        # No bounds of its own and a case value of 0: nothing to derive them from.
        ("flight.flight_path_angle", None, "variable.low", "give both bounds"),
    ],
)
def test_design_variable_rules(default_dict, variable, bounds, path, problem):
    case = dj.case_from_dict(default_dict)
    with pytest.raises(dj.CaseError) as error:
        minimum_design(case, variable=variable, bounds=bounds, sensitivities=False)
    assert error.value.path == path and problem in error.value.problem
    # The case file's [[optimize.variables]] applies the same rule (another system's
    # variable is allowed there: it is left out while designing this one).
    if path == "variable.parameter" and "not read" not in problem:
        entry = {"parameter": variable, "low": 1.0, "high": 2.0}
        with pytest.raises(dj.CaseError) as error_in_file:
            dj.case_from_dict({**default_dict, "optimize": {"variables": [entry]}})
        assert problem in error_in_file.value.problem


def test_bounds_and_where_they_come_from(default_dict):
    case = dj.case_from_dict(default_dict)
    mass = float(default_dict["vehicle"]["mass"])
    # No bounds of its own: a decade either side of the case's value, not the
    # mortar's 1..200 m/s.
    # (grid=4: only the bounds are checked here, except for the last two designs.)
    derived = minimum_design(case, variable="vehicle.mass", sensitivities=False, grid=4)
    assert derived.bounds == (mass / 10, mass * 10)
    assert derived.bounds_source == "derived"
    # ... clipped to the physical range (bag.wake_factor <= 1.5).
    wake = float(default_dict["bag"]["wake_factor"])
    clipped = minimum_design(
        case.with_system("drogue"),
        variable="bag.wake_factor",
        sensitivities=False,
        grid=4,
    )
    assert clipped.bounds == (wake / 10, min(10 * wake, 1.5))
    # The system's own, the case's override, one bound given, both given.
    assert minimum_design(case, sensitivities=False, grid=4).bounds == (1.0, 200.0)
    entry = {"parameter": "mortar.ejection_velocity", "low": 2.0, "high": 150.0}
    overridden = dj.case_from_dict({**default_dict, "optimize": {"variables": [entry]}})
    from_case = minimum_design(overridden, sensitivities=False)
    assert (from_case.bounds, from_case.bounds_source) == ((2.0, 150.0), "case")
    one = minimum_design(case, bounds=(None, 120.0), sensitivities=False, grid=4)
    assert (one.bounds, one.bounds_source) == ((1.0, 120.0), "system+given")
    both = minimum_design(case, bounds=(5.0, 120.0), sensitivities=False)
    assert (both.bounds, both.bounds_source) == ((5.0, 120.0), "given")
    assert both.value == pytest.approx(from_case.value, rel=1e-8)
    assert both.to_json()["bounds_source"] == "given"


def test_cli_minimum_json(capsys):
    from deployjax.internal import main

    assert main(["minimum", "--system", "drogue", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"system", "variable", "value", "binding", "sensitivities"} <= set(out)
    assert out["system"] == "drogue" and out["variable"] == "drogue.drag_area"
    assert out["binding"] == "deployment_time"
    assert np.isfinite(out["sensitivities"]["vehicle.mass"])


def test_cli_minimum_text_and_bad_variable(capsys):
    from deployjax.internal import main

    assert main(["minimum"]) == 0
    text = capsys.readouterr().out
    assert "binding constraint: min_tension" in text and "infeasible" in text
    bad = run_deployjax("minimum", "--variable", "vehicle.mas")
    assert bad.returncode == 2 and "vehicle.mas" in bad.stderr
    assert "Traceback" not in bad.stderr
    for options, message in (
        (["--variable", "simulation.rtol"], "--variable: "),
        (["--variable", "rocket.thrust"], "not read by the mortar system"),
        (["--low", "300"], "--low/--high: must satisfy 0 < low < high"),
        (["--high", "nan"], "--high: must be a finite number"),
        (["--variable", "bag.wake_factor", "--high", "3"], "--high: must be in"),
    ):
        assert main(["minimum", *options]) == 2, options
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, (options, err)
    assert main(["minimum", "--variable", "vehicle.mass"]) == 0
    assert "(derived: a decade either side of the case's value)" in (
        capsys.readouterr().out
    )


def test_a_margin_that_changes_sign_twice_between_grid_points(default_dict):
    # 19 s allowed, 20 s simulated: a drogue too small stalls within a second
    # (deployment_time met), one that only just fails to stall crawls to the time
    # limit (not met), a large one arrives in time. The smallest drogue that
    # reaches full stretch (the full_stretch root) arrives after 20 s; the answer is
    # the deployment_time root above it, where every constraint holds. (Once this
    # reported the full_stretch root, infeasible with nothing named violated.)
    default_dict["constraints"]["max_deployment_time"] = 19.0
    default_dict["constraints"]["min_tension"] = -1.0e6
    case = dj.case_from_dict(default_dict, system="drogue")
    design = minimum_design(case, variable="drogue.drag_area", sensitivities=False)
    assert design.binding == "deployment_time" and design.feasible
    assert design.violated == () and min(design.margins.values()) >= 0
    time = dj.simulate(dj.set_parameter(case, "drogue.drag_area", design.value))
    assert float(time.deployment_time) == pytest.approx(19.0, abs=1e-9)
    assert time.status == dj.Status.full_stretch
    shorter = dj.simulate(
        dj.set_parameter(case, "drogue.drag_area", design.value * (1 - 1e-6))
    )
    assert float(shorter.deployment_time) > 19.0


def test_reaction_load_sensitivities_match_re_solved_minima(default_dict):
    # The shortest mortar stroke whose eq. (9) load stays within the limit: the
    # reaction_load branch of the implicit-function-theorem sensitivities.
    default_dict["mortar"]["ejection_velocity"] = 45.0
    case = dj.case_from_dict(default_dict)
    design = _check_ift(
        case,
        "mortar.stroke",
        ("mortar.ejection_velocity", "constraints.max_reaction_load", "bag.mass"),
    )
    assert design.binding == "reaction_load" and design.feasible


@pytest.mark.parametrize(
    ("time_limit", "allowed", "shortfall", "short_of_it"),
    [
        # With time to spare (a 200 s run, 150 s allowed), the smallest drogue is
        # the one that just does not stall. The margin jumps there (a run that just
        # stalls stops metres short, where its rate touched zero); the sensitivities
        # come from the short side. Measured agreement 2e-8.
        (200.0, 150.0, 1e-3, "stall"),
        # The smallest drogue that reaches full stretch within the run's 20 s (25 s
        # allowed, so the time limit decides). Here the rate at full stretch jumps
        # from zero to 8 m/s at the root; the reached side's derivatives were 1 %
        # off the re-solved minima (the test once allowed 2e-2 for it), the short
        # side's agree to 1.1e-7 (measured).
        (20.0, 25.0, 1e-6, "time_limit"),
    ],
    ids=["stall", "time_limit"],
)
def test_full_stretch_sensitivities_match_re_solved_minima(
    default_dict, time_limit, allowed, shortfall, short_of_it
):
    default_dict["simulation"]["time_limit"] = time_limit
    default_dict["constraints"]["max_deployment_time"] = allowed
    default_dict["constraints"]["min_tension"] = -1.0e6
    case = dj.case_from_dict(default_dict, system="drogue")
    design = _check_ift(
        case,
        "drogue.drag_area",
        ("vehicle.mass", "bag.wake_factor", "drogue.mass"),
    )
    assert design.binding == "full_stretch" and design.feasible
    below = dj.set_parameter(case, "drogue.drag_area", (1 - shortfall) * design.value)
    assert dj.status_name(dj.simulate(below).status) == short_of_it
