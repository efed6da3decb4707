"""The snatch phase after full stretch (the ``[snatch]`` table), against closed forms,
conservation laws and an independent scipy integration (its derivatives against
finite differences: tests/test_gradients.py)."""

import copy
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import deployjax as dj

G0 = 9.80665
STIFFNESS = 480_000.0  # N per unit strain


def _case(
    default_dict, system, *, snatch=None, changes=None, attached=None, tight=False
):
    """The default case run with ``system`` and a ``[snatch]`` table; ``tight``:
    solver tolerances 1e-12 (for comparisons with closed forms and references)."""
    data = copy.deepcopy(default_dict)
    data["deployment"]["system"] = system
    if tight:
        data["simulation"] = {"rtol": 1e-12, "atol": 1e-12}
    data["snatch"] = {"stiffness": STIFFNESS, **(snatch or {})}
    if attached is not None:
        data["bag"]["attached"] = attached
    for path, value in (changes or {}).items():
        table, key = path.split(".")
        data[table][key] = value
    return dj.case_from_dict(data)


def _total(default_dict, key):
    return sum(s[key] for s in default_dict["parachute"]["sections"])


# ---------------------------------------------------------------- closed form


def test_undamped_snatch_without_aerodynamics_is_the_two_mass_spring(default_dict):
    # Tiny density: no aerodynamic force; level flight: no gravity along the path.
    # A drogue (mass 1 kg) so that something is arrested with a free bag too.
    case = _case(
        default_dict,
        "drogue",
        changes={"atmosphere.density": 1e-12, "drogue.initial_rate": 30.0},
        tight=True,
    )
    result = dj.simulate(case)
    assert dj.status_name(result.status) == "full_stretch"
    carried = default_dict["vehicle"]["mass"] + _total(default_dict, "mass")
    arrested = default_dict["drogue"]["mass"] + default_dict["bag"]["mass"]
    reduced = carried * arrested / (carried + arrested)
    length = _total(default_dict, "length")
    spring = STIFFNESS / length
    rate = float(result.rate_at_end)
    peak = rate * math.sqrt(spring * reduced)
    # Measured at rtol 1e-12: 5e-11 relative (6e-9 at the default rtol 1e-8).
    assert float(result.snatch_load) == pytest.approx(peak, rel=1e-9)
    # Energy: (1/2) m_eff u^2 = (1/2) k e_max^2, e_max = strain * length.
    elongation = float(result.max_strain) * length
    assert 0.5 * spring * elongation**2 == pytest.approx(
        0.5 * reduced * rate**2, rel=1e-9
    )  # measured 1e-10
    # A quarter period of the two-mass oscillator after full stretch.
    quarter = 0.5 * math.pi * math.sqrt(reduced / spring)
    assert float(result.snatch_time - result.deployment_time) == pytest.approx(
        quarter, rel=1e-9
    )  # measured 3e-11
    # Momentum: at the peak both masses move at the common speed.
    vehicle_speed = float(result.vehicle_velocity_at_end)
    common = (carried * vehicle_speed + arrested * (vehicle_speed - rate)) / (
        carried + arrested
    )
    series = result.snatch_series
    last = np.asarray(series.valid).nonzero()
    state = np.asarray(series.state)[last][-1]
    # Measured: 2e-13.
    assert state[2] == pytest.approx(common, rel=1e-11)
    assert state[2] - state[1] == pytest.approx(common, rel=1e-11)  # the pack


def test_a_free_bag_behind_a_mortar_leaves_nothing_to_arrest(default_dict):
    result = dj.simulate(_case(default_dict, "mortar", attached=False))
    assert dj.status_name(result.status) == "full_stretch"
    assert float(result.snatch_load) == 0.0 and float(result.max_strain) == 0.0
    assert float(result.snatch_time) == float(result.deployment_time)


# ------------------------------------------------------ independent reference


def _reference_snatch(data, result, *, burning):
    """The snatch phase integrated by scipy (DOP853 at rtol 1e-12) from the engine's
    state at full stretch, written from the model's equations (``deployjax._snatch``'s
    docstring); the peak located by an event on a central difference of T."""
    vehicle_mass = data["vehicle"]["mass"]
    carried = vehicle_mass + _total(data, "mass")
    length = data["snatch"].get("elastic_length", _total(data, "length"))
    total_length = _total(data, "length")
    spring = data["snatch"]["stiffness"] / length
    zeta = data["snatch"].get("damping_ratio", 0.0)
    density = data["atmosphere"]["density"]
    bag = data["bag"]
    system = data["deployment"]["system"]
    table = data[system]

    def arrested(t, burns):
        mass = bag["mass"]
        if system == "drogue":
            return mass + table["mass"]
        impulse, thrust, isp = (
            table["total_impulse"],
            table["thrust"],
            table["specific_impulse"],
        )
        initial = impulse / (table["mass_fraction"] * isp * G0)
        return mass + initial - thrust / (isp * G0) * min(t, impulse / thrust)

    def tension(t, y, burns):
        m_a = arrested(t, burns)
        damping = 2 * zeta * math.sqrt(spring * carried * m_a / (carried + m_a))
        return max(spring * (y[0] - total_length) + damping * y[1], 0.0)

    def rhs(t, y, burns):
        q = 0.5 * density * y[2] ** 2
        pull = table["wake_factor"] * table["drag_area"] * q
        pull += bag["wake_factor"] * bag["drag_area"] * q
        if system == "rocket" and burns:
            pull += table["thrust"]
        m_a = arrested(t, burns)
        drag = data["vehicle"]["drag_area"] * q
        force = tension(t, y, burns)
        return [
            y[1],
            pull / m_a - drag / carried - (1 / carried + 1 / m_a) * force,
            -(drag + force) / carried,
            0.0,
        ]

    def peak(t, y, burns):
        h = 1e-7
        return (
            tension(t + h, y + h * np.array(rhs(t, y, burns)), burns)
            - tension(t - h, y - h * np.array(rhs(t, y, burns)), burns)
        ) / (2 * h)

    y0 = [
        float(result.deployed_length),
        float(result.rate_at_end),
        float(result.vehicle_velocity_at_end),
        float(result.altitude_at_end),
    ]
    t0 = float(result.deployment_time)
    pieces = [(t0, t0 + 1.0, False)]
    if burning:
        burnout = table["total_impulse"] / table["thrust"]
        pieces = [(t0, burnout, True), (burnout, t0 + 1.0, False)]
    for start, stop, burns in pieces:
        event = lambda t, y, b=burns: peak(t, y, b)  # noqa: E731
        event.terminal, event.direction = True, -1
        solution = solve_ivp(
            rhs,
            (start, stop),
            y0,
            args=(burns,),
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
            events=event,
        )
        if solution.t_events[0].size:
            t_peak, y_peak = solution.t_events[0][0], solution.y_events[0][0]
            return tension(t_peak, y_peak, burns), t_peak
        y0 = solution.y[:, -1]
    raise AssertionError("no tension maximum within a second")


REFERENCE_CASES = {
    "drogue": ("drogue", {}, {}),
    "drogue, damped, shorter elastic length": (
        "drogue",
        {"damping_ratio": 0.2, "elastic_length": 30.0},
        {},
    ),
    "rocket, burnt out": ("rocket", {}, {}),
    # Burnout at 2 s, after full stretch (1.07 s) and the peak: thrusting.
    "rocket, burning": ("rocket", {}, {"rocket.total_impulse": 6000.0}),
    # Burnout at 1.04 s, between full stretch (1.015 s) and the peak (1.047 s).
    "rocket, burnout in the phase": ("rocket", {}, {"rocket.total_impulse": 3120.0}),
}


@pytest.mark.parametrize("name", list(REFERENCE_CASES))
def test_snatch_phase_against_scipy(default_dict, name):
    system, snatch, changes = REFERENCE_CASES[name]
    case = _case(default_dict, system, snatch=snatch, changes=changes, tight=True)
    result = dj.simulate(case)
    assert dj.status_name(result.status) == "full_stretch"
    data = dj.case_to_dict(case)
    burning = system == "rocket" and (
        data["rocket"]["total_impulse"] / data["rocket"]["thrust"]
        > float(result.deployment_time)
    )
    if name == "rocket, burnout in the phase":
        burnout = data["rocket"]["total_impulse"] / data["rocket"]["thrust"]
        assert float(result.deployment_time) < burnout < float(result.snatch_time)
    load, time = _reference_snatch(data, result, burning=burning)
    # Measured at rtol 1e-12: 9e-13 (load) and 8e-12 (time) relative at worst.
    assert float(result.snatch_load) == pytest.approx(load, rel=1e-10)
    assert float(result.snatch_time) == pytest.approx(time, rel=1e-10)


# ------------------------------------------------------------------ gradients
# The snatch load's derivatives (every reported parameter, each system, damped)
# against central differences, and reverse mode under vmap over a batch with stalled
# samples, are in tests/test_gradients.py, with the other results' derivatives (one
# compiled program per system serves both).


# ------------------------------------------------------- without [snatch]


def test_a_case_without_snatch_is_unchanged(default_dict):
    data = copy.deepcopy(default_dict)
    data.pop("snatch")
    data["constraints"].pop("max_snatch_load")
    plain = dj.case_from_dict(data)
    with_snatch = _case(default_dict, "mortar")
    a, b = dj.simulate(plain), dj.simulate(with_snatch)
    assert a.snatch_load is None and a.snatch_time is None and a.max_strain is None
    for name in (
        "deployment_time",
        "deployed_length",
        "rate_at_end",
        "vehicle_velocity_at_end",
        "min_tension",
        "min_tension_time",
    ):
        assert float(getattr(a, name)) == float(getattr(b, name)), name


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
    ],
)
def test_bad_snatch_input_names_the_key(default_dict, change, message):
    data = copy.deepcopy(default_dict)
    for table, keys in change.items():
        if keys is None:
            data.pop(table, None)
        elif table == "snatch":
            data[table] = keys
        else:
            data[table].update(keys)
    with pytest.raises(dj.CaseError) as info:
        dj.case_from_dict(data)
    assert message in str(info.value)


def test_simulate_json_has_null_snatch_without_the_table(default_dict, tmp_path):
    from deployjax.internal import main

    data = copy.deepcopy(default_dict)
    data.pop("snatch")
    data["constraints"].pop("max_snatch_load")
    path = tmp_path / "plain.toml"
    dj.save_case(dj.case_from_dict(data), path)
    import contextlib
    import io
    import json

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["simulate", str(path), "--json"]) == 0
    result = json.loads(out.getvalue())
    assert result["snatch_load"] is None and result["max_strain"] is None
    assert result["status"] == "full_stretch"


# ------------------------------------------------------------------- design


def test_max_snatch_load_is_a_margin_of_minimum_designs(default_dict):
    import optimize

    case = dj.case_from_dict(default_dict).with_system("drogue")
    case = dj.set_parameter(case, "constraints.max_snatch_load", 5000.0)
    answer = optimize.minimum_design(case)  # bound by the deployment time
    load = float(
        dj.simulate(
            answer_case := dj.set_parameter(case, answer.variable, answer.value)
        ).snatch_load
    )
    assert load > 5000.0  # the drogue arrives too fast for a 5 kN limit
    assert answer.violated == ("snatch_load",) and not answer.feasible
    assert answer.margins["snatch_load"] == pytest.approx(5000.0 - load, rel=1e-9)
    # A limit just above the load: the same minimum, feasible.
    relaxed = dj.set_parameter(case, "constraints.max_snatch_load", load * 1.01)
    again = optimize.minimum_design(relaxed)
    assert again.feasible and again.value == pytest.approx(answer.value, rel=1e-9)
    margins = optimize.exact_margins(answer_case)
    assert margins["snatch_load"] == pytest.approx(5000.0 - load, rel=1e-12)
