"""Doors that used to break (issue 33), one test per class, through the command line
and the Python API: outputs onto inputs, inputs that never end, non-finite numbers
under --json, the environment, a coarse search grid, measurement records, and the
Python API's arguments."""

import dataclasses
import json
import math
import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest
import tomli_w
from helpers import ROOT, run_deployjax, split_path, without_type_checks

import deployjax as dj
import optimize
from deployjax.internal import DEFAULT_CASE_FILE, MeasurementError, read_measurements

BUILTIN_CASES = ROOT / "deployjax" / "cases"


# -- outputs onto inputs --------------------------------------------------------------


def test_an_output_onto_a_builtin_case_is_refused(run_cli):
    # No CASE: montecarlo reads the built-in dispersed case, which --samples named.
    target = BUILTIN_CASES / "dispersed.toml"
    before = target.read_bytes()
    try:
        status, out, err = run_cli("montecarlo", "-n", "8", "--samples", target)
    finally:  # a regression must not leave the repository's case replaced
        if target.read_bytes() != before:
            target.write_bytes(before)
            pytest.fail("montecarlo replaced the built-in dispersed case")
    assert status == 2, err
    assert "--samples" in err and "inside the deployjax package" in err
    assert out == ""
    assert target.read_bytes() == before


def test_an_output_onto_the_redirected_stdout_is_refused(tmp_path):
    # `--samples /dev/stdout --json > out.txt` would replace the printed JSON.
    printed = tmp_path / "out.txt"
    with open(printed, "w") as stdout:
        done = subprocess.run(
            [sys.executable, "-m", "deployjax", "montecarlo", "-n", "8", "--json"]
            + ["--samples", "/dev/stdout"],
            stdout=stdout,
            stderr=subprocess.PIPE,
            text=True,
            timeout=600,
        )
    assert done.returncode == 2, done.stderr
    assert "standard output" in done.stderr and "--samples" in done.stderr
    assert printed.read_text() == ""  # refused before any work: nothing printed


# -- inputs that never end ------------------------------------------------------------


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/null"])
def test_a_device_is_no_case_file(run_cli, device):
    status, out, err = run_cli("simulate", device, "--json")
    assert status == 2
    assert "not a regular file" in err and device in err
    assert out == ""


def test_a_case_file_too_large_is_refused(run_cli, tmp_path):
    huge = tmp_path / "huge.toml"
    with open(huge, "wb") as handle:
        handle.truncate(17 * 2**20)  # sparse: 17 MiB of zeros
    status, _, err = run_cli("simulate", huge)
    assert status == 2 and "larger than 16 MiB" in err


def test_a_case_file_from_stdin():
    done = run_deployjax(
        "simulate", "-", "--json", input_text=DEFAULT_CASE_FILE.read_text()
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["status"] == "full_stretch"


def test_a_measurement_device_is_refused():
    with pytest.raises(MeasurementError, match="not a regular file"):
        read_measurements("/dev/zero")


# -- non-finite numbers under --json ---------------------------------------------------


def test_non_finite_results_are_null_with_the_reason(run_cli, tmp_path, default_dict):
    data = default_dict
    data["atmosphere"]["density"] = 1e308  # the forces overflow
    case = tmp_path / "dense.toml"
    case.write_text(tomli_w.dumps(data))
    status, out, err = run_cli("simulate", case, "--json")
    assert status == 0, err  # a run that failed is a result with its status
    document = json.loads(out)
    text = out.replace(" ", "")
    assert "NaN" not in text and "Infinity" not in text
    listed = document["non_finite"]
    assert "min_tension" in listed["keys"]
    assert "not a finite number" in listed["reason"]
    for key in listed["keys"]:  # each listed place holds null
        node = document
        for token in split_path(key):
            node = node[token]
        assert node is None, key
    assert "min_tension" in err and "not a finite number" in err


# -- the environment ------------------------------------------------------------------


def test_an_unusable_jax_platform_is_one_line():
    done = run_deployjax("simulate", "--json", env={"JAX_PLATFORMS": "cuda"})
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert "JAX_PLATFORMS='cuda'" in lines[0] and "Traceback" not in done.stderr


# -- a coarse search grid -------------------------------------------------------------


def test_a_coarse_grid_costs_evaluations_not_the_answer():
    case = dj.default_case()
    fine = optimize.minimum_design(case, system="mortar", sensitivities=False)
    coarse = optimize.minimum_design(case, system="mortar", grid=4, sensitivities=False)
    assert fine.binding != "lower_bound"
    assert coarse.binding == fine.binding
    assert coarse.value == pytest.approx(fine.value, rel=1e-7)


# -- measurement records --------------------------------------------------------------


def _record(tmp_path, rows):
    path = tmp_path / "record.csv"
    path.write_text("t,x\n" + "".join(f"{t!r},{x!r}\n" for t, x in rows))
    return path


def test_a_record_before_the_ejection_is_refused(run_cli, tmp_path):
    rows = [(-1.0, 0.0)] + [(0.01 * i, 0.05 * i) for i in range(1, 30)]
    path = _record(tmp_path, rows)
    status, _, err = run_cli("fit", BUILTIN_CASES / "ground_test.toml", path)
    assert status == 2, err
    assert "times start at 0" in err and str(path) in err
    with pytest.raises(MeasurementError, match="times start at 0"):
        read_measurements(path)


def test_positions_outside_the_deployment_are_refused():
    case = dj.load_case(BUILTIN_CASES / "ground_test.toml")
    total = float(case.parachute.total_length)
    time = np.linspace(0.0, 1.0, 20)
    x = np.linspace(0.0, 3.0 * total, 20)
    with pytest.raises(MeasurementError, match="outside the deployment"):
        dj.fit_resistance(case, time, x)
    with pytest.raises(MeasurementError, match="times start at 0"):
        dj.fit_resistance(case, time - 1.0, np.linspace(0.0, 0.5 * total, 20))


# -- the Python API's arguments -------------------------------------------------------


def test_set_parameter_applies_the_case_files_rules():
    case = dj.default_case()
    with pytest.raises(dj.CaseError, match=r"atmosphere\.density: must be"):
        dj.set_parameter(case, "atmosphere.density", -0.004)
    with pytest.raises(dj.CaseError, match=r"vehicle\.mass: must be finite"):
        dj.set_parameter(case, "vehicle.mass", math.nan)
    with pytest.raises(dj.CaseError, match=r"mortar\.ejection_velocity"):
        dj.set_parameters(case, {"mortar.ejection_velocity": np.array([40.0, -1.0])})
    with pytest.raises(dj.CaseError, match=r"vehicle\.mass: expected a number"):
        dj.set_parameter(case, "vehicle.mass", "900")
    with pytest.raises(dj.CaseError, match=r"vehicle\.mass: expected a number"):
        dj.set_parameter(case, "vehicle.mass", True)
    dispersed = dj.load_case(BUILTIN_CASES / "dispersed.toml")
    with pytest.raises(dj.CaseError, match=r"dispersions\[0\]\.std: must be > 0"):
        dj.set_parameter(dispersed, "dispersions[0].std", -1.0)
    with pytest.raises(dj.CaseError, match=r"dispersions\[1\]\.low: must be"):
        dj.set_parameter(dispersed, "dispersions[1].low", -5.0)  # a friction < 0
    # A value in range is set; a traced one is taken as it is.
    assert (
        float(
            dj.get_parameter(
                dj.set_parameter(case, "vehicle.mass", 900.0), "vehicle.mass"
            )
        )
        == 900.0
    )


def test_the_python_api_refuses_what_the_command_line_refuses():
    case = dj.default_case()
    with without_type_checks():  # the functions' own refusals, not the annotations'
        with pytest.raises(TypeError, match="case: expected a deployjax.Case"):
            dj.simulate(None)
        with pytest.raises(ValueError, match="gradient_case: None is not shaped"):
            dj.gradient_by_path(None, case)
        with pytest.raises(ValueError, match="status: 99 is not a status code"):
            dj.status_name(99)
        with pytest.raises(ValueError, match="sample_times: must be non-decreasing"):
            dj.simulate(case, sample_times=[0.2, 0.1])
        with pytest.raises(ValueError, match=r"grid: must be in \[4, 10000\]"):
            optimize.minimum_design(case, grid=2)
        with pytest.raises(ValueError, match=r"max_iterations: must be in \[1, "):
            optimize.optimize_design(case, max_iterations=0)
        with pytest.raises(TypeError, match="case: expected a deployjax.Case"):
            optimize.minimum_design({"vehicle": {}})
    assert dj.status_name(0) == dj.status_name(dj.Status.full_stretch)


# -- a constraint that cannot be evaluated ---------------------------------------------


def test_a_constraint_that_cannot_be_evaluated_is_violated():
    # A run at full stretch whose snatch load is not a number (the lines' model
    # overflowed): the constraint fails by the whole limit, never passes.
    case = dj.default_case()
    result = dj.simulate(case)
    assert dj.status_name(result.status) == "full_stretch"
    limit = float(case.constraints.max_snatch_load)
    met = optimize.margins_from_result(case, result)["snatch_load"]
    assert float(met) == pytest.approx(limit - float(result.snatch_load), rel=1e-12)
    broken = dataclasses.replace(result, snatch_load=jnp.asarray(jnp.nan))
    assert float(optimize.margins_from_result(case, broken)["snatch_load"]) == -limit
    # Short of full stretch (nothing to snatch), the margin is the whole limit.
    short = dataclasses.replace(broken, status=dj.Status.stall)
    assert float(optimize.margins_from_result(case, short)["snatch_load"]) == limit


# -- draws outside a model's range ----------------------------------------------------


def test_draws_stay_inside_the_atmosphere_models_range(default_dict):
    # The US 1976 atmosphere covers 0 to 86 km. Bounds outside it are refused (a
    # uniform over -1 to 90 km); an unbounded distribution's tail is truncated.
    data = default_dict
    data["atmosphere"] = {"model": "us1976"}
    data["flight"]["altitude"] = 80000.0
    uniform = {"distribution": "uniform", "low": -1000.0, "high": 90000.0}
    data["dispersions"] = [{"parameter": "flight.altitude", **uniform}]
    with pytest.raises(
        dj.CaseError, match=r"dispersions\[0\]\.low: must be in \[0, 86000\]"
    ):
        dj.case_from_dict(data)
    normal = {"distribution": "normal", "std": 5000.0}
    data["dispersions"] = [{"parameter": "flight.altitude", **normal}]
    case = dj.case_from_dict(data)
    altitudes = dj.draw_samples(case, range(200), seed=0)["flight.altitude"]
    # A truncated normal: inside the range, about a fifth of it above 84 km.
    assert altitudes.max() <= 86000.0 and np.mean(altitudes > 84000.0) > 0.1
    with pytest.raises(dj.CaseError, match=r"flight\.altitude: must be"):
        dj.set_parameter(case, "flight.altitude", 90000.0)


# -- messages that name the actual cause ------------------------------------------------


def test_an_empty_output_name_is_named_as_such(run_cli):
    status, _, err = run_cli("simulate", "--plot", "")
    assert status == 2 and "--plot: an empty file name" in err


def test_a_tiny_weight_is_not_called_too_large(run_cli):
    args = ["--ground-pack-weight", "5e-324", "--flight-pack-weight", "300"]
    args += ["--vehicle-weight", "8000", "--ground-velocity", "40"]
    args += ["--ground-pressure", "101325", "--flight-pressure", "300"]
    args += ["--bore-area", "0.07", "--stroke", "0.6"]
    status, _, err = run_cli("flight-velocity", *args)
    assert status == 2
    assert "far too large or too small" in err and "too large:" not in err


def test_gravity_on_a_level_flight_path_is_an_unread_dispersion(default_dict):
    data = default_dict
    data["flight"]["flight_path_angle"] = 0.0
    data["dispersions"] = [
        {"parameter": "planet.gravity", "distribution": "normal", "std": 0.1}
    ]
    case = dj.case_from_dict(data)
    unread = dict(dj.unread_dispersions(case))
    assert "flight path is level" in unread["planet.gravity"]
    data["flight"]["flight_path_angle"] = 30.0
    assert dj.unread_dispersions(dj.case_from_dict(data)) == ()


def test_a_solver_failure_names_both_causes():
    description = dj.Status[dj.Status.solver_failure]  # the item's message
    assert "max_steps" in description and "overflowed" in description


# -- what the property-based test found ------------------------------------------------


def test_written_plots_leave_no_figure_open(run_cli, tmp_path):
    # 2,000 option sets in one process opened a figure per Monte-Carlo plot and
    # never closed it (matplotlib warned at 20).
    import matplotlib.pyplot as plt

    before = len(plt.get_fignums())
    for name in ("a.png", "b.png"):
        status, _, err = run_cli("montecarlo", "-n", "4", "--plot", tmp_path / name)
        assert status == 0, err
        assert (tmp_path / name).stat().st_size > 0
    assert len(plt.get_fignums()) == before
