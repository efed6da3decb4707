"""The simulation against an independent scipy reference, closed-form limits and a
conservation law."""

import copy

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import PASSES_THEN_STALLS, parameter_difference, without_inflation
from reference import reference_simulate

import deployjax
from deployjax import (
    Status,
    canonical_case,
    case_from_dict,
    get_parameter,
    segment_at,
    simulate,
    simulate_case,
    status_name,
    tension_profile,
    unfurled_mass_to,
)
from deployjax.internal import result_jacobian

SYSTEMS = ("mortar", "drogue", "rocket")


def _three_sections(d):
    d["parachute"]["sections"] = [
        {
            "name": "riser",
            "length": 8.0,
            "mass": 2.0,
            "friction": 15.0,
            "pressure_parameter": 0.02,
        },
        {
            "name": "suspension lines",
            "length": 24.0,
            "mass": 4.0,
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
    return d


def _stall(d):
    d["mortar"]["ejection_velocity"] = 9.0
    return d


def _assert_matches_reference(d, system=None):
    # Tolerances about 10x the worst error measured over the ten cases that use
    # this check (default tolerance of the case): deployment time 9.4e-9, deployed
    # length 8.9e-9 (a stall), rate at end 5.4e-8 (|rate| 7e-16 at a stall),
    # vehicle speed 6.9e-10, min T_V 1.4e-7 of max(|T_V|, 1 N) (3.3e-7 for the
    # climbing mortar of the gravity test: a factor of 3).
    ref = reference_simulate(d, system)
    result = simulate(case_from_dict(d, system=system))
    assert status_name(result.status) == ref["status"]
    np.testing.assert_allclose(
        result.deployment_time, ref["deployment_time"], rtol=1e-7
    )
    np.testing.assert_allclose(
        result.deployed_length, ref["deployed_length"], rtol=1e-7
    )
    if ref["status"] == "stall":
        assert abs(float(result.rate_at_end)) < 1e-9
    else:
        np.testing.assert_allclose(result.rate_at_end, ref["rate_at_end"], rtol=5e-7)
    np.testing.assert_allclose(
        result.vehicle_velocity_at_end, ref["vehicle_velocity_at_end"], rtol=1e-8
    )
    scale = max(abs(ref["min_tension"]), 1.0)
    assert abs(float(result.min_tension) - ref["min_tension"]) < 1e-6 * scale
    return result, ref


@pytest.fixture
def default_dict(default_dict):
    """The default case without ``[inflation]``: this module checks the deployment
    to full stretch against the references (the opening is test_inflation.py's)."""
    return without_inflation(default_dict)


@pytest.mark.parametrize("system", SYSTEMS)
def test_default_case_matches_reference(default_dict, system):
    result, ref = _assert_matches_reference(default_dict, system)
    assert ref["status"] == "full_stretch"


@pytest.mark.parametrize("system", SYSTEMS)
def test_three_sections_match_reference(default_dict, system):
    _assert_matches_reference(_three_sections(default_dict), system)


def test_stall_matches_reference(default_dict):
    result, ref = _assert_matches_reference(_stall(default_dict), "mortar")
    assert ref["status"] == "stall"
    assert result.status == Status.stall


def test_drogue_stall_and_time_limit_match_reference(default_dict):
    d = copy.deepcopy(default_dict)
    d["drogue"]["drag_area"] = 0.05
    _, ref = _assert_matches_reference(d, "drogue")
    assert ref["status"] == "stall"
    d = copy.deepcopy(default_dict)
    d["simulation"]["time_limit"] = 2.0
    _, ref = _assert_matches_reference(d, "drogue")
    assert ref["status"] == "time_limit"


def test_rocket_burnout_after_full_stretch_and_climbing_flight(default_dict):
    d = _three_sections(default_dict)
    d["rocket"]["total_impulse"] = 6000.0  # burns past full stretch
    d["flight"]["flight_path_angle"] = 25.0
    _assert_matches_reference(d, "rocket")


def test_full_stretch_reached_just_before_the_rate_falls_to_zero():
    # The reference's events are found by sign at its step ends, and in its step x
    # passes 42 m and comes back below it before xdot reaches 0: it reports a stall
    # (tests/reference.py, "Known limitation"). Its dense output still says when x
    # reached 42 m; deployjax must end there at full stretch.
    import tomllib
    from importlib import resources

    from helpers import set_path
    from scipy.optimize import brentq

    path = resources.files("deployjax") / "cases" / "dispersed.toml"
    data = tomllib.loads(path.read_text())
    case = deployjax.load_case(path)
    for key, value in PASSES_THEN_STALLS.items():
        set_path(data, key, value)
        case = deployjax.set_parameter(case, key, value)
    last = reference_simulate(data)["solutions"][-1]
    crossing = brentq(
        lambda t: last["sol"](t)[0] - 42.0, last["t_start"], last["t_end"], xtol=1e-14
    )
    result = simulate(case)
    assert status_name(result.status) == "full_stretch"
    assert float(result.deployed_length) == pytest.approx(42.0, abs=1e-9)
    # measured: 3.0e-6 s (at 0.079 m/s a length error of 2e-7 m is 3e-6 s) and
    # 7.5e-5 m/s.
    assert abs(float(result.deployment_time) - crossing) < 1e-5
    assert abs(float(result.rate_at_end) - last["sol"](crossing)[1]) < 3e-4


@pytest.mark.parametrize("system", SYSTEMS)
@pytest.mark.parametrize("angle", [35.0, -50.0], ids=["climbing", "descending"])
def test_gravity_along_the_flight_path_matches_reference(default_dict, system, angle):
    """Gravity's component along the path, g sin(gamma), in eq. (2) and eq. (4),
    for each system climbing and descending: the run, the altitude it ends at and
    the minimum T_V against the reference, and far from level flight's (so that a
    wrong sign or a missing term cannot pass)."""
    d = copy.deepcopy(default_dict)
    d["flight"]["flight_path_angle"] = angle
    result, ref = _assert_matches_reference(d, system)
    assert ref["status"] == "full_stretch"
    start = d["flight"]["altitude"]
    climbed = float(result.altitude_at_end) - start
    # Measured: the altitude change within 1.2e-8 (relative) of the reference's.
    np.testing.assert_allclose(climbed, ref["altitude_at_end"] - start, rtol=4e-8)
    assert np.sign(climbed) == np.sign(angle)
    level = reference_simulate(default_dict, system)
    # g sin(gamma) over the run changes the vehicle's speed by about g sin(gamma) t.
    expected_change = abs(9.80665 * np.sin(np.radians(angle)) * ref["deployment_time"])
    change = abs(ref["vehicle_velocity_at_end"] - level["vehicle_velocity_at_end"])
    assert 0.5 * expected_change < change < 1.5 * expected_change


def test_us1976_atmosphere_descending(default_dict):
    d = default_dict
    d["atmosphere"] = {"model": "us1976"}
    d["flight"].update(altitude=12000.0, velocity=150.0, flight_path_angle=-60.0)
    atmosphere = deployjax.US1976Atmosphere()
    # The atmosphere's own values (tested in tests/test_atmosphere.py), compiled
    # once: called op by op at every step of the reference, they took a minute.
    density, pressure = jax.jit(atmosphere.density_at), jax.jit(atmosphere.pressure_at)
    ref = reference_simulate(
        d,
        "drogue",
        density=lambda h: np.asarray(density(jnp.asarray(h, dtype=float))),
        pressure=lambda h: np.asarray(pressure(jnp.asarray(h, dtype=float))),
    )
    result = simulate(case_from_dict(d, system="drogue"))
    np.testing.assert_allclose(
        result.deployment_time, ref["deployment_time"], rtol=1e-6
    )
    np.testing.assert_allclose(result.rate_at_end, ref["rate_at_end"], rtol=1e-5)
    np.testing.assert_allclose(
        result.altitude_at_end, ref["altitude_at_end"], rtol=1e-8
    )


def _vacuum(d, sections):
    d["atmosphere"] = {"model": "constant", "density": 0.0, "pressure": 0.0}
    d["parachute"]["sections"] = sections
    return d


def test_closed_form_no_aerodynamics_no_resistance(default_dict):
    # Eq. (1) reduces to xddot = -m' xdot^2 / (m_v + m' x): (m_v + m' x) xdot is
    # constant, so xdot = xdot0 m_v / (m_v + m' x), t = (x + m' x^2 / (2 m_v)) / xdot0
    # and T_V = m' xdot^2 m_v / (m_v + m' x).
    length, mass, vehicle_mass, rate0 = 40.0, 8.0, 800.0, 30.0
    d = _vacuum(
        default_dict,
        [
            {
                "name": "all",
                "length": length,
                "mass": mass,
                "friction": 0.0,
                "pressure_parameter": 0.0,
            }
        ],
    )
    d["mortar"]["ejection_velocity"] = rate0
    d["vehicle"]["mass"] = vehicle_mass
    result = simulate(case_from_dict(d))
    density = mass / length
    t_full = (length + density * length**2 / (2 * vehicle_mass)) / rate0
    rate_full = rate0 * vehicle_mass / (vehicle_mass + mass)
    assert result.status == Status.full_stretch
    np.testing.assert_allclose(result.deployment_time, t_full, rtol=1e-8)
    np.testing.assert_allclose(result.rate_at_end, rate_full, rtol=1e-8)
    history = result.history()
    x = history["x"]
    np.testing.assert_allclose(
        history["rate"], rate0 * vehicle_mass / (vehicle_mass + density * x), rtol=1e-8
    )
    np.testing.assert_allclose(
        history["t"],
        (x + density * x**2 / (2 * vehicle_mass)) / rate0,
        rtol=1e-8,
        atol=1e-12,
    )
    tension = (
        density * history["rate"] ** 2 * vehicle_mass / (vehicle_mass + density * x)
    )
    np.testing.assert_allclose(history["tension"], tension, rtol=1e-8)
    # Tension falls monotonically: its minimum is at full stretch.
    np.testing.assert_allclose(result.min_tension, tension[-1], rtol=1e-8)
    np.testing.assert_allclose(result.min_tension_time, t_full, rtol=1e-8)


@pytest.mark.parametrize("system", ["mortar", "drogue"])
def test_momentum_conserved_without_external_forces(default_dict, system):
    # Density 0 and level flight remove drag and gravity: the momentum of vehicle,
    # unfurled parachute and bag (bag velocity v - xdot, eq. A2) must be constant,
    # with friction and the pressure term (p_inf > 0) acting inside the system.
    d = _three_sections(default_dict)
    d["atmosphere"] = {"model": "constant", "density": 0.0, "pressure": 287.0}
    d["drogue"]["initial_rate"] = 45.0  # no drag in vacuum: thrown like a mortar
    d["mortar"]["ejection_velocity"] = 45.0
    case = case_from_dict(d, system=system)
    result = simulate(case)
    assert result.status == Status.full_stretch
    h = result.history()
    unfurled = np.asarray(unfurled_mass_to(case.parachute, jnp.asarray(h["x"])))
    extractor = d["drogue"]["mass"] if system == "drogue" else 0.0
    exit_mass = sum(s["mass"] for s in d["parachute"]["sections"]) - unfurled
    exit_mass = exit_mass + d["bag"]["mass"] + extractor
    momentum = (d["vehicle"]["mass"] + unfurled) * h["vehicle_velocity"] + exit_mass * (
        h["vehicle_velocity"] - h["rate"]
    )
    np.testing.assert_allclose(momentum, momentum[0], rtol=1e-10)
    # ... while energy is dissipated (friction and inelastic pick-up of the lines).
    assert h["vehicle_velocity"][-1] < h["vehicle_velocity"][0]


def test_tension_profile_eq6(default_dict):
    case = case_from_dict(default_dict)
    result = simulate(case)
    h = result.history()
    i = len(h["t"]) // 3
    state = jnp.array(
        [h["x"][i], h["rate"][i], h["vehicle_velocity"][i], h["altitude"][i]]
    )
    section = int(
        np.searchsorted(
            np.cumsum([s.length for s in case.parachute.sections]), h["x"][i]
        )
    )
    segment = segment_at(case, section, False)
    distance = jnp.linspace(0.0, state[0], 50)
    profile = np.asarray(tension_profile(state, case, segment, distance))
    np.testing.assert_allclose(profile[0], h["tension"][i], rtol=1e-12)
    # At the bag mouth: m' xdot^2 + F_re (eq. A3).
    s = default_dict["parachute"]["sections"][section]
    rate = float(state[1])
    k_rate = s["pressure_parameter"] * rate
    mouth = (
        s["mass"] / s["length"] * rate**2
        + s["friction"]
        + 287.0 * 0.2 * k_rate / (1 + k_rate)
    )
    np.testing.assert_allclose(profile[-1], mouth, rtol=1e-12)
    # The vehicle decelerates, so the tension falls from the bag mouth to the vehicle:
    # monotone in distance.
    assert np.all(np.diff(profile) >= -1e-9)


def test_vmap_equals_loop(default_dict):
    case = case_from_dict(default_dict)
    velocities = jnp.array([5.0, 20.0, 38.0, 55.0])
    frictions = jnp.array([10.0, 30.0, 80.0, 300.0])

    def build(v, f):
        c = eqx.tree_at(lambda c: c.mortar.ejection_velocity, case, v)
        return eqx.tree_at(lambda c: c.parachute.sections[1].friction, c, f)

    batch = jax.vmap(build)(velocities, frictions)
    batched = eqx.filter_jit(jax.vmap(lambda c: simulate_case(c, save_series=False)))(
        batch
    )
    statuses = set()
    for i in range(len(velocities)):
        single = simulate(build(velocities[i], frictions[i]), save_series=False)
        statuses.add(status_name(single.status))
        assert int(deployjax.status_code(batched.status)[i]) == int(
            deployjax.status_code(single.status)
        )
        for name in (
            "deployment_time",
            "deployed_length",
            "rate_at_end",
            "min_tension",
            "min_tension_time",
            "vehicle_velocity_at_end",
        ):
            np.testing.assert_allclose(
                getattr(batched, name)[i], getattr(single, name), rtol=1e-12, atol=1e-12
            )
    assert statuses == {
        "stall",
        "full_stretch",
    }  # one stalled sample does not abort the batch


def test_stall_at_start(default_dict):
    d = default_dict
    d["rocket"]["thrust"] = 50.0  # less than the bag friction: the pack never moves
    result = simulate(case_from_dict(d, system="rocket"))
    assert result.status == Status.stall
    assert float(result.deployment_time) == 0.0
    assert float(result.deployed_length) == 0.0


def test_solver_failure_is_a_status(default_dict):
    d = default_dict
    d["simulation"]["max_steps"] = 3
    result = simulate(case_from_dict(d))
    assert result.status == Status.solver_failure
    assert np.isfinite(float(result.deployment_time))


def test_changing_a_value_does_not_recompile(default_dict):
    from deployjax.internal import simulate_jit as _simulate_jit

    case = case_from_dict(default_dict)
    simulate(case)

    def compiled():
        # Executables of the stored function, and of its plain jit (used when the
        # store is off): neither may grow when only values change.
        return len(_simulate_jit._programs), _simulate_jit.plain._cached._cache_size()

    before = compiled()
    simulate(eqx.tree_at(lambda c: c.vehicle.mass, case, jnp.asarray(900.0)))
    simulate(
        eqx.tree_at(lambda c: c.parachute.sections[0].length, case, jnp.asarray(25.0))
    )
    assert compiled() == before


@pytest.mark.parametrize("system", SYSTEMS)
def test_tension_curvature_is_the_second_derivative_along_the_trajectory(
    default_dict, system
):
    # The polish of an interior minimum takes d^2T_V/dt^2 from a central difference
    # of dT_V/dt (deployjax/_model/dynamics.py); here it is checked against the exact
    # second derivative along the flow, a nested jax.jvp written in the test, at
    # states across both sections and (rocket) both sides of burnout. Measured:
    # 1e-14 to 3.6e-10 relative.
    from deployjax.internal import (
        segment_at,
        tension_and_rate,
        tension_curvature,
        vector_field,
    )

    case = canonical_case(case_from_dict(default_dict, system=system))
    dynamics = deployjax.FlightDynamics()
    lengths = [float(s.length) for s in case.parachute.sections]

    def exact(time, state, segment):
        def rate(t, y):
            return tension_and_rate(t, y, case, segment, dynamics)[1]

        field = vector_field(time, state, (case, segment, dynamics))
        return jax.jvp(rate, (time, state), (jnp.ones_like(time), field))[1]

    both = jax.jit(
        lambda t, y, segment: (
            tension_curvature(t, y, case, segment, dynamics),
            exact(t, y, segment),
        )
    )
    checked = 0
    for time, x, rate in ((0.05, 2.0, 40.0), (0.6, 20.0, 30.0), (1.4, 35.0, 20.0)):
        section = int(x > lengths[0])
        for burning in (True, False) if system == "rocket" else (False,):
            segment = segment_at(case, section, burning)
            state = jnp.array([x, rate, 440.0, float(case.flight.altitude)])
            (tension, slope, curvature), expected = both(
                jnp.asarray(time), state, segment
            )
            assert np.isfinite(float(expected)) and abs(float(expected)) > 0
            assert abs(float(curvature) - float(expected)) <= 1e-8 * abs(
                float(expected)
            ), (time, burning, float(curvature), float(expected))
            reference_tension, reference_slope = tension_and_rate(
                time, state, case, segment, dynamics
            )
            np.testing.assert_allclose(tension, reference_tension, rtol=1e-14)
            np.testing.assert_allclose(slope, reference_slope, rtol=1e-12)
            checked += 1
    assert checked == (6 if system == "rocket" else 3)


def test_sample_times_of_any_length_share_one_program(default_dict):
    # simulate pads the sample times to a power of two (at least 256) and cuts the
    # samples back: a request of another length reuses the program, and its samples
    # are those of the longer request, bit for bit.
    from deployjax.internal import simulate_jit

    def compiled():
        return len(simulate_jit._programs), simulate_jit.plain._cached._cache_size()

    case = case_from_dict(default_dict)
    times = np.linspace(0.0, 1.0, 400)
    longer = simulate(case, save_series=False, sample_times=times)
    before = compiled()
    shorter = simulate(case, save_series=False, sample_times=times[:300])
    assert compiled() == before
    assert shorter.samples.time.shape == (300,) and shorter.samples.state.shape == (
        300,
        4,
    )
    np.testing.assert_array_equal(shorter.samples.time, times[:300])
    np.testing.assert_array_equal(shorter.samples.state, longer.samples.state[:300])
    np.testing.assert_array_equal(shorter.samples.valid, longer.samples.valid[:300])
    assert bool(np.all(shorter.samples.valid))
    for name in ("deployment_time", "min_tension", "min_tension_time"):
        assert float(getattr(shorter, name)) == float(getattr(longer, name))


def test_interior_minimum_of_tension(default_dict):
    # A short, high-friction riser, then the canopy, drogue: T_V falls then rises
    # again while the canopy unfurls, so its minimum is inside a segment, where the
    # Hermite refinement (not a step point) must find it.
    d = default_dict
    d["parachute"]["sections"][0].update(length=4.0, mass=0.6, friction=150.0)
    ref = reference_simulate(d, "drogue")
    case = canonical_case(case_from_dict(d, system="drogue"))
    result = simulate(case)
    boundary_time = ref["segments"][1][0]
    assert boundary_time + 0.1 < ref["min_tension_time"] < ref["deployment_time"] - 0.1
    np.testing.assert_allclose(result.min_tension, ref["min_tension"], rtol=1e-7)
    np.testing.assert_allclose(
        result.min_tension_time, ref["min_tension_time"], rtol=1e-3
    )
    # Without the series no step is saved: the minimum is the solver's running one
    # (deployjax/_engine/tracking.py), and it must match the reference just as well.
    unsaved = simulate(case, save_series=False)
    np.testing.assert_allclose(unsaved.min_tension, ref["min_tension"], rtol=1e-7)
    np.testing.assert_allclose(
        unsaved.min_tension_time, ref["min_tension_time"], rtol=1e-3
    )
    # Its derivative is the envelope-theorem one: check against finite differences.
    jacobian = result_jacobian(case)[1]["min_tension"]

    def min_tension(moved):
        return simulate(moved, save_series=False).min_tension

    for path in ("drogue.drag_area", "parachute.sections[1].friction", "vehicle.mass"):
        step = 1e-5 * float(get_parameter(case, path))
        fd = parameter_difference(min_tension, case, path, step)
        assert abs(jacobian[path] - fd) <= 1e-4 * abs(fd)
