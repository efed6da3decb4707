"""The SQP design optimizer (optimize.optimize_design) and the trade study:
reported designs checked with the plain simulation and the independent scipy
reference model, agreement with the exact minimum designs, gradients of the
objective and of the margins against finite differences, infeasible problems, bad
starts, extra design variables, and the CLI."""

import json

import numpy as np
import pytest
from helpers import parameter_difference
from reference import reference_simulate

import deployjax as dj
from deployjax.internal import main
from optimize import (
    CONSTRAINTS,
    design_variables,
    exact_margins,
    minimum_design,
    objective,
    optimize_design,
    trade_study,
    weight_breakdown,
)
from optimize.internal import DesignProblem

SYSTEMS = ("mortar", "drogue", "rocket")


@pytest.fixture
def strong_dict(default_dict):
    """The default case with a vehicle that takes a mortar's reaction load, so that
    every system has a feasible design."""
    default_dict["constraints"]["max_reaction_load"] = 60000.0
    return default_dict


def _single_variable(case, system):
    return design_variables(case, system)[:1]


@pytest.fixture(scope="module")
def single_designs():
    """Each system optimized over its main variable alone (strong vehicle)."""
    import tomllib

    from conftest import DEFAULT_CASE

    d = tomllib.loads(DEFAULT_CASE.read_text())
    d["constraints"]["max_reaction_load"] = 60000.0
    case = dj.case_from_dict(d)
    return d, {
        s: optimize_design(case, system=s, variables=_single_variable(case, s))
        for s in SYSTEMS
    }


@pytest.mark.parametrize("system", SYSTEMS)
def test_agrees_with_exact_minimum(single_designs, system):
    d, designs = single_designs
    design = designs[system]
    exact = minimum_design(dj.case_from_dict(d), system=system, sensitivities=False)
    assert design.feasible and exact.feasible
    (value,) = design.design.values()
    # Measured: 6.4e-10 (mortar), 1.2e-8 (drogue), 6.5e-10 (rocket); the optimizer
    # aims a hair inside the feasible side. Tolerance 1e-7, a factor of 8 over the
    # worst (was 5e-3).
    assert value == pytest.approx(exact.value, rel=1e-7)
    assert exact.binding in design.active


@pytest.mark.parametrize("system", SYSTEMS)
def test_reported_design_is_feasible_in_the_reference_model(single_designs, system):
    # Feasibility is checked by an independently written scipy integration of the
    # report's equations, not only by the simulation the optimizer used.
    d, designs = single_designs
    design = designs[system]
    for path, value in design.design.items():
        table, key = path.split(".")
        d[table][key] = value
    ref = reference_simulate(d, system)
    limits = d["constraints"]
    assert ref["status"] == "full_stretch"
    assert ref["min_tension"] >= limits["min_tension"] - 1e-4
    assert ref["deployment_time"] <= limits["max_deployment_time"] + 1e-7
    assert all(m >= 0 for m in exact_margins(design.case).values())
    # The objective is the weight breakdown's total, at the reported design.
    assert design.objective == pytest.approx(float(objective(design.case)))


def test_two_variable_rocket_is_no_heavier_than_one(strong_dict, single_designs):
    _, designs = single_designs
    case = dj.case_from_dict(strong_dict)
    both = optimize_design(case, system="rocket")
    assert set(both.design) == {"rocket.total_impulse", "rocket.thrust"}
    assert both.feasible
    assert all(m >= 0 for m in exact_margins(both.case).values())
    assert both.objective <= designs["rocket"].objective * (1 + 1e-6)
    # The thrust is used: the optimum moved it from the case's 3000 N.
    assert both.design["rocket.thrust"] != pytest.approx(3000.0, rel=1e-3)


def test_extra_design_variable_from_the_case(strong_dict, single_designs):
    # Freeing the lines' pressure parameter K (vent holes, as the report suggests)
    # can only lower the mortar's weight, and the result stays within its bounds.
    _, designs = single_designs
    strong_dict["optimize"]["variables"] = [
        {
            "parameter": "parachute.sections[0].pressure_parameter",
            "low": 0.01,
            "high": 0.05,
        }
    ]
    case = dj.case_from_dict(strong_dict)
    assert [v.parameter for v in design_variables(case, "mortar")] == [
        "mortar.ejection_velocity",
        "parachute.sections[0].pressure_parameter",
    ]
    assert [v.parameter for v in design_variables(case, "rocket")][:2] == [
        "rocket.total_impulse",
        "rocket.thrust",
    ]
    design = optimize_design(case, system="mortar")
    assert design.feasible
    assert all(m >= 0 for m in exact_margins(design.case).values())
    k = design.design["parachute.sections[0].pressure_parameter"]
    assert 0.01 <= k <= 0.05
    assert design.objective <= designs["mortar"].objective * (1 + 1e-6)


def test_infeasible_problem_is_reported(default_dict):
    # Default vehicle: T_V >= 0 needs 38.9 m/s, whose eq. (9) load exceeds 20 kN.
    case = dj.case_from_dict(default_dict)
    design = optimize_design(case, system="mortar", max_iterations=150)
    assert not design.feasible
    assert "reaction_load" in design.violated
    margins = exact_margins(design.case)
    assert margins == pytest.approx(design.margins)
    assert all((margins[c] < 0) == (c in design.violated) for c in CONSTRAINTS)
    assert design.to_json()["feasible"] is False


def test_infeasible_report_from_a_start_that_meets_tension():
    # At 42 m/s only the reaction load is violated. The l1 violation is smaller
    # inside the stall region below 33 m/s (three margins violated a little), where
    # the first search ends; the restart keeps the margins its start meets and
    # reports the design that violates the reaction load alone, and the least: the
    # tension-binding minimum (the exact minimum design, by bracketing).
    case = dj.default_case()
    design = optimize_design(
        case, system="mortar", start={"mortar.ejection_velocity": 42.0}
    )
    assert design.violated == ("reaction_load",)
    exact = minimum_design(case, system="mortar", sensitivities=False)
    assert exact.violated == ("reaction_load",)
    # Measured 3.6e-7 (the stationary point's tolerance, 1e-6 in coordinates).
    assert design.design["mortar.ejection_velocity"] == pytest.approx(
        exact.value, rel=2e-6
    )


@pytest.mark.parametrize(
    ("system", "start", "bad_status"),
    [
        ("mortar", {"mortar.ejection_velocity": 2.0}, "stall"),
        ("drogue", {"drogue.drag_area": 0.02}, "stall"),
    ],
)
def test_bad_start_still_finds_a_feasible_design(
    strong_dict, system, start, bad_status
):
    case = dj.case_from_dict(strong_dict)
    start_case = dj.set_parameters(case.with_system(system), start)
    assert dj.status_name(dj.simulate(start_case).status) == bad_status
    design = optimize_design(case, system=system, start=start)
    assert design.history[0].status == bad_status
    assert design.feasible
    assert all(m >= 0 for m in exact_margins(design.case).values())
    exact = minimum_design(case, system=system, sensitivities=False)
    (value,) = design.design.values()
    # Measured as from the case's start (6.4e-10, 1.2e-8): tolerance 1e-7 (was 5e-3).
    assert value == pytest.approx(exact.value, rel=1e-7)


def test_infeasible_within_bounds(strong_dict):
    # A drogue no larger than 0.5 m^2 cannot reach full stretch in 2 s.
    strong_dict["optimize"]["variables"] = [
        {"parameter": "drogue.drag_area", "low": 0.05, "high": 0.5}
    ]
    design = optimize_design(dj.case_from_dict(strong_dict), system="drogue")
    assert not design.feasible and design.violated
    assert design.design["drogue.drag_area"] <= 0.5


@pytest.mark.parametrize("system", SYSTEMS)
def test_objective_gradient_matches_finite_differences(default_dict, system):
    import jax

    from deployjax import canonical_case

    case = canonical_case(dj.case_from_dict(default_dict).with_system(system))
    gradient = dj.gradient_by_path(jax.grad(objective)(case), case)
    for path in [v.parameter for v in design_variables(case, system)] + [
        "parachute.sections[1].mass",
        "optimize.structure_weight_per_reaction_load",
    ]:
        h = 1e-6 * abs(float(dj.get_parameter(case, path)))
        fd = parameter_difference(objective, case, path, h)
        assert gradient[path] == pytest.approx(fd, rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("system", SYSTEMS)
def test_margin_gradients_match_finite_differences(strong_dict, system):
    # The optimizer's forward-mode Jacobian of the objective and the margins in its
    # normalised coordinates, against central differences of the plain simulation.
    case = dj.case_from_dict(strong_dict).with_system(system)
    problem = DesignProblem(case, design_variables(case, system))
    z = problem.coordinates([float(dj.get_parameter(case, p)) for p in problem.paths])
    f, g, df, dg, _ = problem.evaluate(z)
    h = 1e-5
    for i in range(len(z)):
        up, down = np.array(z), np.array(z)
        up[i] += h
        down[i] -= h
        m_up, m_down = problem.verify(up), problem.verify(down)
        for j, c in enumerate(problem.constraints):  # snatch_load included
            fd = (m_up[c] - m_down[c]) / (2 * h)
            assert dg[j, i] == pytest.approx(fd, rel=1e-4, abs=1e-6 * problem.scales[j])
        f_up = float(objective(problem.designed_case(up)))
        f_down = float(objective(problem.designed_case(down)))
        assert df[i] == pytest.approx((f_up - f_down) / (2 * h), rel=1e-6, abs=1e-9)


def test_trade_study_recommends_the_lightest_feasible(single_designs, default_dict):
    study = trade_study(dj.case_from_dict(default_dict), max_iterations=200)
    assert set(study.designs) == set(SYSTEMS)
    feasible = {s: d.objective for s, d in study.designs.items() if d.feasible}
    assert study.recommended == min(feasible, key=feasible.get)
    # By name, as the report's Selection says of a low-ballistic-coefficient vehicle
    # with a short allowed deployment time (2 s): "the rocket extractor system
    # produces a smaller reaction load and is the lighter weight system".
    assert study.recommended == "rocket"
    # Issue 31: evaluations within twice IPOPT's on the same problems, derivatives
    # and coordinates (`python benchmarks/optimizer_peer.py`, 2026-12-22: IPOPT 11,
    # 8 and 10 simulations; the SQP 3, 7 and 16 with its polish, the former
    # augmented Lagrangian 60, 53 and 148).
    ipopt = {"mortar": 11, "drogue": 8, "rocket": 10}
    for system, design in study.designs.items():
        assert design.iterations <= 2 * ipopt[system], (system, design.iterations)
    rocket, drogue = study.designs["rocket"], study.designs["drogue"]
    assert rocket.reaction_load < drogue.reaction_load
    # Its weight is eq. (12), W_r = I_T / (zeta I_S), of the reported design,
    # written here again (no reaction load: no structure allowance).
    impulse = rocket.design["rocket.total_impulse"]
    zeta, isp = (
        default_dict["rocket"]["mass_fraction"],
        default_dict["rocket"]["specific_impulse"],
    )
    assert rocket.objective == pytest.approx(impulse / (zeta * isp), rel=1e-12)
    assert not study.designs["mortar"].feasible  # eq. (9) load > 20 kN
    assert study.reasons[0].startswith(f"recommended: {study.recommended}")
    assert any(
        "mortar: infeasible" in r and "reaction_load" in r for r in study.reasons
    )
    breakdown = study.designs["drogue"].weight
    assert breakdown["total"] == pytest.approx(
        sum(v for k, v in breakdown.items() if k != "total")
    )
    assert weight_breakdown(study.designs["drogue"].case)["structure"] > 0
    # The table (issue 32): systems as columns, a unit on every row, binding margins
    # said as such, 100 columns.
    rows = dict(study.rows())
    assert rows["rocket.total_impulse (N s)"] == ["", "", f"{impulse:.5g}"]
    assert (
        rows["drogue.drag_area (m^2)"][1] == f"{drogue.design['drogue.drag_area']:.5g}"
    )
    assert rows["margin deployment_time (s)"][1] == "0 (binding)"
    assert rows["margin min_tension (N)"][2] == "0 (binding)"  # the rocket's
    assert rows["margin reaction_load (N)"][0].startswith("-")  # the mortar's
    unitless = {"feasible", "converged", "status"}
    assert all(label.endswith(")") for label in rows if label not in unitless)
    text = study.table()
    assert max(map(len, text.splitlines())) <= 100, text
    assert "* full_stretch: the rate at full stretch" in text


def test_converged_designs_say_so(single_designs, default_dict):
    _, designs = single_designs
    for design in designs.values():
        assert design.converged and design.termination in ("converged", "stationary")
        assert design.to_json()["converged"] is True
    # The default mortar is infeasible because the physics says so (eq. (9) load),
    # and the optimizer says it converged, so the trade may call it infeasible.
    mortar = optimize_design(dj.case_from_dict(default_dict), system="mortar")
    assert not mortar.feasible and mortar.converged


def test_unconverged_optimizer_says_so(default_dict, capsys):
    # Issue 13, class 7: `trade --max-iterations 1` recommended a design 25 % heavier
    # than the converged one and called the drogue infeasible, without a word.
    case = dj.case_from_dict(default_dict)
    design = optimize_design(case, system="drogue", max_iterations=1)
    assert (design.converged, design.termination) == (False, "max_iterations")
    assert not design.feasible  # the start, drag area 2 m^2, is too slow
    out = design.to_json()
    assert (out["converged"], out["termination"]) == (False, "max_iterations")
    study = trade_study(case, max_iterations=1)
    assert study.to_json()["converged"] is False
    assert "PROVISIONAL" in study.reasons[0]
    assert not any("infeasible" in r for r in study.reasons)
    undecided = [r for r in study.reasons if "undecided" in r]
    assert {r.split(":")[0] for r in undecided} == {
        s for s, d in study.designs.items() if not d.feasible
    }
    rows = dict(study.rows())
    assert rows["converged"] == ["NO"] * len(study.designs)
    assert "NO" not in rows["feasible"]  # "not found yet", not "NO"
    assert main(["optimize", "--system", "drogue", "--max-iterations", "1"]) == 0
    text = capsys.readouterr().out
    assert "no feasible design found yet: NOT CONVERGED" in text
    assert "raise --max-iterations" in text and "INFEASIBLE" not in text
    assert main(["trade", "--max-iterations", "1"]) == 0
    text = capsys.readouterr().out
    assert "PROVISIONAL" in text and "infeasible" not in text.lower()
    # --systems: a subset, the others not run.
    assert main(["trade", "--max-iterations", "1", "--systems", "rocket,drogue"]) == 0
    capsys.readouterr()
    rocket = ["--max-iterations", "1", "--systems", "rocket"]
    assert main(["trade", "--json", *rocket]) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out.splitlines()[-1])
    assert list(out["systems"]) == ["rocket"]
    # stderr is not a terminal here: plain lines instead of progress bars.
    weight = out["systems"]["rocket"]["objective"]
    lines = [line for line in captured.err.splitlines() if "compil" not in line]
    assert lines[:2] == [
        "deployjax: optimizing rocket ...",
        f"deployjax: rocket: 1 iterations, weight {weight:.4g} N",
    ], captured.err


def test_optimize_cli_json(capsys, tmp_path):
    plot = tmp_path / "convergence.png"
    assert main(["optimize", "--system", "drogue", "--json", "--plot", str(plot)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {
        "system",
        "design",
        "weight",
        "objective",
        "feasible",
        "constraints",
        "iterations",
    }
    assert set(out["weight"]) == {"total", "breakdown"}
    assert set(out["constraints"]) == {
        "status",
        "min_tension",
        "deployment_time",
        "reaction_load",
        "snatch_load",  # the default case has a [snatch] table
        "opening_load",  # and an [inflation] table
    }
    assert out["system"] == "drogue" and out["feasible"] is True
    assert list(out["design"]) == ["drogue.drag_area"]
    # The values: the drogue's design is its exact minimum (root finding, itself
    # checked against the reference model in test_minimum.py; measured 1.2e-8
    # apart), bound by the 2 s deployment time, and its weight is the breakdown's.
    exact = minimum_design(dj.default_case(), system="drogue", sensitivities=False)
    assert out["design"]["drogue.drag_area"] == pytest.approx(exact.value, rel=1e-7)
    assert out["active"] == ["deployment_time"] and out["converged"] is True
    assert out["constraints"]["deployment_time"] == pytest.approx(2.0, abs=1e-6)
    assert out["weight"]["total"] == pytest.approx(
        sum(out["weight"]["breakdown"].values()), rel=1e-12
    )
    assert plot.stat().st_size > 10_000


def test_trade_cli_json_and_report(capsys, tmp_path):
    report = tmp_path / "report"
    args = ["trade", "--json", "--report", str(report), "--sweep", "deployment-time"]
    assert main([*args, "--max-iterations", "200"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) >= {"systems", "recommended", "reasons", "sweeps"}
    assert set(out["systems"]) == set(SYSTEMS)
    assert out["recommended"] in SYSTEMS
    assert out["systems"][out["recommended"]]["feasible"] is True
    sweep = out["sweeps"]["deployment-time"]
    assert len(sweep["values"]) == len(sweep["weights"]["drogue"])
    # A longer allowed deployment time never makes the drogue heavier.
    weights = [w for w in sweep["weights"]["drogue"] if w is not None]
    assert len(weights) >= 3
    assert all(
        b <= a * (1 + 1e-6) for a, b in zip(weights[:-1], weights[1:], strict=True)
    )
    for name in (
        "trade.md",
        "trade.json",
        "designs.png",
        "weights.png",
        "sweep_deployment-time.png",
    ):
        assert (report / name).stat().st_size > 100
    markdown = (report / "trade.md").read_text()
    assert "Recommendation" in markdown
    # Every figure the report writes is in its page.
    figures = sorted(p.name for p in report.glob("*.png"))
    assert {f"convergence_{s}.png" for s in SYSTEMS} <= set(figures)
    assert [f for f in figures if f"]({f})" not in markdown] == []


def test_cli_bad_input_exits_2(capsys, tmp_path):
    with pytest.raises(SystemExit) as exit_info:
        main(["optimize", "--max-iterations", "0"])
    assert exit_info.value.code == 2
    bad = tmp_path / "bad.toml"
    bad.write_text(
        dj.default_case_text()
        + '\n[[optimize.variables]]\nparameter = "vehicle.mas"\nlow = 1.0\nhigh = 2.0\n'
    )
    assert main(["optimize", str(bad), "--json"]) == 2
    err = capsys.readouterr().err
    assert "optimize.variables[0].parameter" in err and "vehicle.mass" in err


def test_normalised_coordinates_round_trip():
    # Log scale between positive bounds, linear otherwise (a bound <= 0); the host
    # (NumPy) and compiled (jax.numpy) maps agree, and the ends are the bounds.
    from optimize.internal import design_coordinates as _design_coordinates
    from optimize.internal import design_values as _design_values

    lows, highs = np.array([1.0, -5.0, 0.01]), np.array([200.0, 5.0, 100.0])
    log = (True, False, True)
    z = np.array([0.3, 0.75, 0.5])
    values = _design_values(z, lows, highs, log, xp=np)
    np.testing.assert_allclose(values, [200.0**0.3, 2.5, 1.0], rtol=1e-14)
    np.testing.assert_allclose(
        np.asarray(_design_values(z, lows, highs, log)), values, rtol=1e-14
    )
    np.testing.assert_allclose(
        _design_coordinates(values, lows, highs, log), z, rtol=1e-13
    )
    np.testing.assert_allclose(
        _design_values(np.zeros(3), lows, highs, log, xp=np), lows
    )
    np.testing.assert_allclose(
        _design_values(np.ones(3), lows, highs, log, xp=np), highs
    )
    # Values outside the bounds are clipped into them.
    np.testing.assert_allclose(_design_coordinates(highs * 2, lows, highs, log), 1.0)
