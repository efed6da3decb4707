"""Elastic lines (the ``[snatch]`` table): the hold at line stretch with the canopy
in the bag, the release, the hold after full stretch, against closed forms,
conservation laws, the rigid engine and independent scipy integrations
(``tests/elastic_reference.py``); their derivatives against finite differences are
in tests/test_gradients.py."""

import copy
import math

import numpy as np
import pytest
from elastic_reference import quasi_static_reference, resolved_reference
from helpers import run_deployjax
from reference import reference_simulate

import deployjax as dj

RIGID_RESULTS = (
    "deployment_time",
    "deployed_length",
    "rate_at_end",
    "vehicle_velocity_at_end",
    "min_tension",
    "min_tension_time",
)


def _data(default_dict, system="mortar", *, release=None, snatch=None, tight=True):
    """The default case with ``system``, a release load and ``[snatch]`` keys;
    ``tight``: solver tolerances 1e-12 (comparisons with references)."""
    data = copy.deepcopy(default_dict)
    data["deployment"]["system"] = system
    if tight:
        data["simulation"] = {"rtol": 1e-12, "atol": 1e-12}
    data["snatch"].update(snatch or {})
    # The snatch alone: the inflation after it is tests/test_inflation.py's (its
    # stiff, undamped lines would ring through the fill: steps grow as sqrt(EA)).
    data.pop("inflation", None)
    data["constraints"].pop("max_opening_load", None)
    if release is not None:
        data["bag"]["canopy_release_load"] = release
    return data


def _rigid(data):
    """``data`` without elastic lines."""
    rigid = copy.deepcopy(data)
    rigid.pop("snatch")
    rigid["bag"].pop("canopy_release_load", None)
    rigid["constraints"].pop("max_snatch_load", None)
    return rigid


def _simulate(data):
    return dj.simulate(dj.case_from_dict(data))


def _line_stretch(data):
    """The rigid reference's state at the end of the lines (section 0)."""
    reference = reference_simulate(_rigid(data))
    first = reference["solutions"][0]
    assert first["section_index"] == 0
    return first["t_end"], first["y_end"]


# ------------------------------------------------------------- rigid limit


@pytest.mark.parametrize("system", ["mortar", "drogue", "rocket"])
def test_progressive_pay_out_leaves_the_deployment_of_the_rigid_engine(
    default_dict, system
):
    # Release load 0 (the default): the canopy pays out as the lines come out, and
    # up to full stretch the run is the report's, to rounding (the two programs
    # differ; measured: 2.4e-13 relative at worst, the drogue's rate at the end).
    data = _data(default_dict, system, tight=False)
    elastic, rigid = _simulate(data), _simulate(_rigid(data))
    assert rigid.snatch_load is None and rigid.line_stretch_time is None
    for name in RIGID_RESULTS:
        assert float(getattr(elastic, name)) == pytest.approx(
            float(getattr(rigid, name)), rel=1e-12
        ), name


@pytest.mark.parametrize("system", ["mortar", "drogue", "rocket"])
def test_stiff_lines_holding_the_canopy_tend_to_the_rigid_engine(default_dict, system):
    # A 2 kN release load: the hold lasts k times less as EA grows, and the results
    # at full stretch converge to the rigid engine's (and the scipy reference's) as
    # 1/EA.
    data = _data(default_dict, system, release=2000.0)
    rigid = reference_simulate(_rigid(data))
    errors = []
    for stiffness in (1e8, 1e9):
        data["snatch"]["stiffness"] = stiffness
        result = _simulate(data)
        assert dj.status_name(result.status) == "full_stretch"
        error = max(
            abs(float(getattr(result, name)) / rigid[name] - 1.0)
            for name in ("deployment_time", "rate_at_end", "min_tension")
        )
        errors.append(error)
    # Measured: 1.6e-4 to 7.8e-4 at 1e8, ten times less at 1e9.
    assert errors[0] < 1e-3
    assert errors[1] == pytest.approx(errors[0] / 10, rel=0.1)


# ---------------------------------------------------------- the locked canopy


def test_a_locked_canopy_is_the_two_mass_spring_from_its_pre_tension(default_dict):
    # No air (density and pressure 1e-12), level flight, no damping, a canopy that
    # is never released: from line stretch the lines are a spring between the
    # vehicle with the lines and the bag with the canopy, starting from the lines'
    # pay-out tension T0 = m' u^2 + F_fr with the bag moving away at u.
    data = _data(default_dict, "drogue", release=1e9)
    data["atmosphere"] = {"model": "constant", "density": 1e-12, "pressure": 1e-12}
    data["drogue"]["initial_rate"] = 30.0
    result = _simulate(data)
    assert dj.status_name(result.status) == "canopy_retained"
    lines, canopy = data["parachute"]["sections"]
    carried = data["vehicle"]["mass"] + lines["mass"]
    arrested = canopy["mass"] + data["bag"]["mass"] + data["drogue"]["mass"]
    reduced = carried * arrested / (carried + arrested)
    spring = data["snatch"]["stiffness"] / lines["length"]
    t_ls, y_ls = _line_stretch(data)
    u = y_ls[1]
    # Line stretch: the rigid pay-out of the lines with the canopy in the pack
    # (measured: 2.5e-11 relative, the reference's own tolerance).
    assert float(result.line_stretch_time) == pytest.approx(t_ls, rel=1e-9)
    assert float(result.line_stretch_rate) == pytest.approx(u, rel=1e-9)
    pretension = lines["mass"] / lines["length"] * u**2 + lines["friction"]
    peak = math.sqrt(pretension**2 + spring * reduced * u**2)
    # Measured 2e-13 relative at rtol 1e-12.
    assert float(result.line_stretch_load) == pytest.approx(peak, rel=1e-10)
    assert float(result.snatch_load) == float(result.line_stretch_load)
    assert dj.SNATCH_EVENTS[int(result.snatch_event)] == "line_stretch"
    # Energy: (1/2) m_eff u^2 + T0^2 / (2k) = T^2 / (2k) at the peak.
    assert 0.5 * reduced * u**2 + pretension**2 / (2 * spring) == pytest.approx(
        float(result.line_stretch_load) ** 2 / (2 * spring), rel=1e-10
    )
    # The time of the peak: e = A sin(w t + phi), e0 = T0/k, de/dt(0) = u.
    omega = math.sqrt(spring / reduced)
    phase = math.atan2(pretension / spring * omega, u)
    after = (math.pi / 2 - phase) / omega
    assert float(result.snatch_time - result.line_stretch_time) == pytest.approx(
        after, rel=1e-10
    )
    # Momentum: at the peak both masses move at the common speed.
    vehicle = y_ls[2]
    common = (carried * vehicle + arrested * (vehicle - u)) / (carried + arrested)
    assert float(result.vehicle_velocity_at_end) == pytest.approx(common, rel=1e-11)
    assert float(result.rate_at_end) == pytest.approx(0.0, abs=1e-9)
    # The canopy stayed in the bag: the deployed length is the lines'.
    assert float(result.deployed_length) == pytest.approx(lines["length"], rel=1e-14)
    assert float(result.max_strain) == pytest.approx(peak / 2.0e5, rel=1e-10)


def test_the_line_stretch_load_lies_between_the_jump_and_the_locked_canopy(
    default_dict,
):
    # The inelastic jump: the canopy's pay-out tension as the lines come out,
    # m'_c u^2 + F_re(u) of the canopy section (eq. A3), from the rigid reference.
    data = _data(default_dict, "mortar")
    t_ls, y_ls = _line_stretch(data)
    canopy = data["parachute"]["sections"][1]
    k_u = canopy["pressure_parameter"] * y_ls[1]
    pressure = data["atmosphere"]["pressure"] * data["bag"]["area"]
    jump = (
        canopy["mass"] / canopy["length"] * y_ls[1] ** 2
        + canopy["friction"]
        + pressure * k_u / (1 + k_u)
    )
    loads = {}
    for release in (0.0, 500.0, 2000.0, 5000.0, 1e9):
        loads[release] = float(
            _simulate(_data(default_dict, release=release)).line_stretch_load
        )
    assert loads[0.0] == pytest.approx(jump, rel=1e-10)
    # Held until 500 N (a few ms), the bag is slower when the canopy pays out:
    # the jump is a little lower (measured: -0.45 %).
    assert 0.99 * loads[0.0] < loads[500.0] < loads[0.0]
    assert loads[2000.0] == pytest.approx(2000.0, rel=1e-12)
    assert loads[5000.0] == pytest.approx(5000.0, rel=1e-12)
    locked = loads[1e9]
    assert jump < loads[2000.0] < loads[5000.0] < locked
    # The lumped estimate of the issue: u sqrt(k m_eff), 9.4 kN; the hold starts
    # from the lines' tension and the air decelerates the bag: 9.18 kN.
    assert 9000.0 < locked < 9500.0


# ---------------------------------------------------- independent references

REFERENCE_CASES = {
    "mortar, progressive": ("mortar", None, {}, {}),
    "mortar, released at 2 kN": ("mortar", 2000.0, {}, {}),
    "mortar, never released": ("mortar", 20000.0, {}, {}),
    "mortar, free bag": ("mortar", 2000.0, {}, {"bag.attached": False}),
    "drogue, released at 3 kN, damped": (
        "drogue",
        3000.0,
        {"damping_ratio": 0.2, "elastic_length": 36.0},
        {},
    ),
    "rocket, burnt out, released at 3 kN": ("rocket", 3000.0, {}, {}),
    # Gravity along the path in the holds (the vehicle's eq. 2 term, g sin gamma):
    # climbing and descending.
    "mortar, climbing at 40 deg, released at 2 kN": (
        "mortar",
        2000.0,
        {},
        {"flight.flight_path_angle": 40.0},
    ),
    "rocket, descending at 60 deg, released at 3 kN": (
        "rocket",
        3000.0,
        {},
        {"flight.flight_path_angle": -60.0},
    ),
    # The hold after full stretch without the bag (a free bag: the drogue alone is
    # arrested, no bag mass and no bag drag); progressive pay-out, so the snatch is
    # that hold's.
    "drogue, progressive, free bag": ("drogue", None, {}, {"bag.attached": False}),
    # Burnout at 0.867 s: the rocket burns through line stretch (0.859 s) and
    # out during the hold (to 3 kN in about 13 ms).
    "rocket, burning through line stretch": (
        "rocket",
        3000.0,
        {},
        {"rocket.total_impulse": 2600.0},
    ),
}


@pytest.mark.parametrize("name", list(REFERENCE_CASES))
def test_elastic_lines_against_scipy(default_dict, name):
    system, release, snatch, changes = REFERENCE_CASES[name]
    data = _data(default_dict, system, release=release, snatch=snatch)
    for path, value in changes.items():
        table, key = path.split(".")
        data[table][key] = value
    result = _simulate(data)
    reference = quasi_static_reference(data)
    assert dj.status_name(result.status) == reference["status"]
    if name == "rocket, burning through line stretch":
        burnout = data["rocket"]["total_impulse"] / data["rocket"]["thrust"]
        assert float(result.line_stretch_time) < burnout < float(result.deployment_time)
    # Measured at rtol 1e-12: 4e-11 relative at worst (times, rates, loads). A
    # rate that ends at zero (the locked canopy's peak) is held to 2e-8 m/s: the
    # reference locates that peak on a central difference of T (1.2e-8 m/s off).
    for key in (
        "deployment_time",
        "rate_at_end",
        "min_tension",
        "line_stretch_time",
        "line_stretch_rate",
        "line_stretch_load",
        "snatch_load",
        "snatch_time",
        "vehicle_velocity_at_end",
    ):
        expected = reference[key]
        assert float(getattr(result, key)) == pytest.approx(
            expected, rel=1e-9, abs=2e-8 if key == "rate_at_end" else 1e-9
        ), key
    event = dj.SNATCH_EVENTS[int(result.snatch_event)]
    assert event == reference["snatch_event"]


def test_a_hold_that_begins_below_one_newton(default_dict):
    # A frictionless, all but massless canopy (5 g, K = 0): the mouth tension at
    # line stretch, where the hold begins, is m' xdot^2, about 0.4 N. The lines'
    # tension starts there (the spring's clamp at zero plays no part) and rises to
    # the release.
    data = _data(default_dict, "mortar", release=2000.0)
    canopy = data["parachute"]["sections"][1]
    canopy.update(friction=0.0, pressure_parameter=0.0, mass=0.005)
    result = _simulate(data)
    reference = quasi_static_reference(data)
    mouth_tension = (
        canopy["mass"] / canopy["length"] * reference["line_stretch_rate"] ** 2
    )
    assert 0.0 < mouth_tension < 1.0
    for key in ("line_stretch_load", "line_stretch_time", "snatch_load", "snatch_time"):
        assert float(getattr(result, key)) == pytest.approx(
            reference[key], rel=1e-9, abs=1e-9
        ), key


def test_the_lines_are_undamped_unless_the_table_says(default_dict):
    # The documented defaults of a Snatch built in Python: no damping, the whole
    # length elastic; the same as the case file's.
    lines = dj.Snatch(stiffness=1.0e5)
    assert float(lines.damping_ratio) == 0.0 and lines.elastic_length is None
    data = _data(default_dict)
    data["snatch"] = {"stiffness": 1.0e5}
    assert float(dj.case_from_dict(data).snatch.damping_ratio) == 0.0


def test_a_free_bag_behind_a_mortar_snatches_at_line_stretch(default_dict):
    # The bag leaves the canopy at full stretch (nothing left to arrest then), but
    # at line stretch it still holds the canopy: the snatch is there.
    data = _data(default_dict, "mortar", tight=False)
    data["bag"]["attached"] = False
    result = _simulate(data)
    assert dj.status_name(result.status) == "full_stretch"
    assert dj.SNATCH_EVENTS[int(result.snatch_event)] == "line_stretch"
    assert float(result.snatch_load) == float(result.line_stretch_load) > 1000.0


# ---------------------------------------------------- the quasi-static limit


@pytest.fixture(scope="module")
def resolved(request):
    """The default mortar with the pay-out's relaxation resolved (Radau)."""
    import tomllib

    from conftest import DEFAULT_CASE

    base = tomllib.loads(DEFAULT_CASE.read_text())
    out = {}
    for release in (0.0, 2000.0, 20000.0):
        data = _data(base, release=release, tight=False)
        out[release] = (quasi_static_reference(data), resolved_reference(data))
    return out


@pytest.mark.parametrize("release", [0.0, 2000.0, 20000.0])
def test_the_quasi_static_pay_out_against_the_resolved_relaxation(resolved, release):
    # The pay-out relaxes the lines' elongation in tau = (dT_b/dxdot) / k, 0.7 ms
    # (lines) to 7 ms (canopy) on the default case; deployjax takes it as zero.
    # Measured differences: times 1.0e-3 (line stretch) and 7.2e-4 (full stretch),
    # rates 5.6e-4 and 2.1e-3, the line-stretch load -4.0 % at release 0 (the
    # resolved tension rises to the jump over a few ms while the bag slows), -0.20 %
    # for the locked canopy, 0 at 2 kN (released at its load).
    quasi, full = resolved[release]
    assert full["line_stretch_time"] == pytest.approx(
        quasi["line_stretch_time"], rel=2e-3
    )
    assert full["line_stretch_rate"] == pytest.approx(
        quasi["line_stretch_rate"], rel=1e-3
    )
    if release < 20000.0:
        assert full["deployment_time"] == pytest.approx(
            quasi["deployment_time"], rel=2e-3
        )
        assert full["rate_at_end"] == pytest.approx(quasi["rate_at_end"], rel=5e-3)
    # The quasi-static load is conservative: never below the resolved one.
    load, resolved_load = quasi["line_stretch_load"], full["line_stretch_load"]
    assert resolved_load <= load * (1 + 1e-9)
    assert resolved_load >= 0.95 * load


# ------------------------------------------------------- without [snatch]


def test_a_case_without_snatch_has_no_elastic_results(default_dict):
    result = _simulate(_rigid(default_dict))
    for name in (
        "line_stretch_time",
        "line_stretch_rate",
        "line_stretch_load",
        "snatch_load",
        "snatch_time",
        "snatch_event",
        "max_strain",
        "snatch_series",
    ):
        assert getattr(result, name) is None, name


def test_a_run_short_of_line_stretch_snatches_nothing(default_dict):
    data = _data(default_dict, "mortar", tight=False)
    data["mortar"]["ejection_velocity"] = 9.0  # stalls in the lines
    result = _simulate(data)
    assert dj.status_name(result.status) == "stall"
    assert math.isnan(float(result.line_stretch_time))
    assert math.isnan(float(result.snatch_load))
    assert math.isnan(float(result.line_stretch_load))


def test_a_batch_mixes_stalls_holds_and_releases(default_dict):
    import jax
    import jax.numpy as jnp

    case = dj.canonical_case(
        dj.case_from_dict(_data(default_dict, release=0.0, tight=False))
    )
    velocities = jnp.array([9.0, 38.0, 38.0, 38.0])
    releases = jnp.array([0.0, 0.0, 2000.0, 1e9])

    def run(velocity, release):
        c = dj.set_parameter(case, "mortar.ejection_velocity", velocity)
        c = dj.set_parameter(c, "bag.canopy_release_load", release)
        return dj.simulate_case(c, save_series=False)

    batch = jax.jit(jax.vmap(run))(velocities, releases)
    names = dj.status_names(batch.status)
    assert names == ["stall", "full_stretch", "full_stretch", "canopy_retained"]
    for i in range(4):
        single = dj.simulate(
            dj.set_parameter(
                dj.set_parameter(case, "mortar.ejection_velocity", velocities[i]),
                "bag.canopy_release_load",
                releases[i],
            ),
            save_series=False,
        )
        for name in ("deployment_time", "line_stretch_load", "snatch_load"):
            np.testing.assert_allclose(
                np.asarray(getattr(batch, name))[i],
                float(getattr(single, name)),
                rtol=1e-12,
            )


# --------------------------------------------------- case file, command line


@pytest.mark.parametrize(
    "change, message",
    [
        ({"snatch": {}}, "snatch: missing required key 'stiffness'"),
        ({"snatch": {"stiffness": -1.0}}, "snatch.stiffness: must be > 0, got -1.0"),
        (
            {"snatch": {"stiffness": 1e5, "damping_ratio": 2.0}},
            "snatch.damping_ratio: must be in [0, 1], got 2.0",
        ),
        (
            {"snatch": {"stiffness": 1e5, "stifness": 1.0}},
            "snatch: unknown key 'stifness'",
        ),
        (
            {"bag": {"attached": 1}},
            "bag.attached: expected true or false, got number 1",
        ),
        (
            {"snatch": None, "constraints": {"max_snatch_load": 4000.0}},
            "max_snatch_load needs a [snatch] table",
        ),
        (
            {"bag": {"canopy_release_load": -5.0}},
            "bag.canopy_release_load: must be >= 0, got -5.0",
        ),
        (
            {"bag": {"canopy_release_load": float("inf")}},
            "bag.canopy_release_load",
        ),
        (
            {"bag": {"canopy_release_load": float("nan")}},
            "bag.canopy_release_load",
        ),
        (
            {
                "snatch": None,
                "constraints": {"max_snatch_load": None},
                "bag": {"canopy_release_load": 1000.0},
            },
            "bag.canopy_release_load needs a [snatch] table",
        ),
    ],
)
def test_bad_elastic_input_names_the_key(default_dict, change, message):
    data = copy.deepcopy(default_dict)
    for table, keys in change.items():
        if keys is None:
            data.pop(table, None)
        elif table == "snatch":
            data[table] = keys
        else:
            for key, value in keys.items():
                if value is None:
                    data[table].pop(key, None)
                else:
                    data[table][key] = value
    with pytest.raises(dj.CaseError) as info:
        dj.case_from_dict(data)
    assert message in str(info.value)


def test_a_release_load_needs_a_canopy_section(default_dict):
    data = copy.deepcopy(default_dict)
    data["parachute"]["sections"] = data["parachute"]["sections"][:1]
    data["bag"]["canopy_release_load"] = 1000.0
    with pytest.raises(dj.CaseError) as info:
        dj.case_from_dict(data)
    assert "canopy_release_load needs a parachute of at least two sections" in str(
        info.value
    )


def test_a_bad_release_load_exits_2_from_the_command_line(default_dict, tmp_path):
    import tomli_w

    data = copy.deepcopy(default_dict)
    data["bag"]["canopy_release_load"] = -1.0
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(data))
    done = run_deployjax("simulate", path, "--json")
    assert done.returncode == 2
    assert "bag.canopy_release_load: must be >= 0" in done.stderr
    assert "Traceback" not in done.stderr


def test_simulate_json_reports_line_stretch_and_the_snatch_event(run_cli, tmp_path):
    import json

    data = dj.case_to_dict(dj.default_case())
    data["bag"]["canopy_release_load"] = 20000.0  # never released
    path = tmp_path / "locked.toml"
    dj.save_case(dj.case_from_dict(data), path)
    code, out, _ = run_cli("simulate", str(path), "--json")
    assert code == 0
    result = json.loads(out)
    assert result["status"] == "canopy_retained"
    assert result["snatch_event"] == "line_stretch"
    assert result["line_stretch_load"] == pytest.approx(result["snatch_load"])
    assert result["line_stretch_time"] < result["snatch_time"]
    code, out, _ = run_cli("simulate", str(path))
    assert "line stretch:" in out and "canopy stayed in the bag" in out


def test_simulate_json_has_null_snatch_without_the_table(default_dict, tmp_path):
    from deployjax.internal import main

    data = _rigid(default_dict)
    path = tmp_path / "plain.toml"
    dj.save_case(dj.case_from_dict(data), path)
    import contextlib
    import io
    import json

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["simulate", str(path), "--json"]) == 0
    result = json.loads(out.getvalue())
    for key in ("snatch_load", "max_strain", "line_stretch_load", "snatch_event"):
        assert result[key] is None, key
    assert result["status"] == "full_stretch"


# ------------------------------------------------------------------- design


def test_max_snatch_load_is_a_margin_of_minimum_designs(default_dict):
    import optimize

    case = dj.case_from_dict(default_dict).with_system("drogue")
    case = dj.set_parameter(case, "constraints.max_snatch_load", 3000.0)
    answer = optimize.minimum_design(case)  # bound by the deployment time
    load = float(
        dj.simulate(
            answer_case := dj.set_parameter(case, answer.variable, answer.value)
        ).snatch_load
    )
    assert load > 3000.0  # the drogue arrives too fast for a 3 kN limit
    assert answer.violated == ("snatch_load",) and not answer.feasible
    assert answer.margins["snatch_load"] == pytest.approx(3000.0 - load, rel=1e-9)
    # A limit just above the load: the same minimum, feasible.
    relaxed = dj.set_parameter(case, "constraints.max_snatch_load", load * 1.01)
    again = optimize.minimum_design(relaxed)
    assert again.feasible and again.value == pytest.approx(answer.value, rel=1e-9)
    margins = optimize.exact_margins(answer_case)
    assert margins["snatch_load"] == pytest.approx(3000.0 - load, rel=1e-12)


def test_max_snatch_load_constrains_the_line_stretch_load(default_dict):
    import optimize

    # A canopy held until 6 kN: the mortar's snatch is at line stretch, and a
    # 5 kN limit is violated there whatever the full stretch gives.
    data = copy.deepcopy(default_dict)
    data["bag"]["canopy_release_load"] = 6000.0
    data["constraints"]["max_snatch_load"] = 5000.0
    case = dj.case_from_dict(data)
    result = dj.simulate(case)
    assert dj.SNATCH_EVENTS[int(result.snatch_event)] == "line_stretch"
    margins = optimize.exact_margins(case)
    assert margins["snatch_load"] == pytest.approx(
        5000.0 - float(result.line_stretch_load), rel=1e-12
    )
