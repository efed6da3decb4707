"""Self-checks of the reference implementation ``tests/reference.py``.

Every check here is against something independent of the reference: closed-form
solutions, conservation laws, exact event placement, other integrators, or a
brute-force scan. Run with ``-s`` to print the default case's figures.
"""

import copy
import math
import tomllib

import numpy as np
import pytest
from reference import G0, derivatives, reference_simulate, tension_at_vehicle
from scipy.integrate import quad

DEFAULT_TOML = """
name = "default: the report's example, a 38 m/s mortar that leaves the lines slack (the trade fixes it)"
[planet]
gravity = 9.80665
[atmosphere]
model = "constant"
density = 0.0040
pressure = 287.0
[flight]
velocity = 450.0
altitude = 40000.0
flight_path_angle = 0.0
[vehicle]
mass = 800.0
drag_area = 26.6
[[parachute.sections]]
name = "suspension lines"
length = 30.0
mass = 5.0
friction = 30.0
pressure_parameter = 0.05
[[parachute.sections]]
name = "canopy"
length = 12.0
mass = 22.0
friction = 60.0
pressure_parameter = 0.10
[bag]
mass = 3.0
drag_area = 0.20
area = 0.20
wake_factor = 0.3
[deployment]
system = "mortar"
[mortar]
ejection_velocity = 38.0
stroke = 0.6
bore_area = 0.07
[drogue]
drag_area = 2.0
wake_factor = 0.6
mass = 1.0
initial_rate = 5.0
[rocket]
total_impulse = 1500.0
thrust = 3000.0
specific_impulse = 200.0
mass_fraction = 0.5
drag_area = 0.01
wake_factor = 0.5
initial_rate = 0.0
[constraints]
min_tension = 0.0
max_deployment_time = 2.0
max_reaction_load = 20000.0
[simulation]
time_limit = 20.0
"""

SYSTEMS = ("mortar", "drogue", "rocket")


def default_case() -> dict:
    return tomllib.loads(DEFAULT_TOML)


def total_length(case) -> float:
    return sum(s["length"] for s in case["parachute"]["sections"])


def vacuum(case, *, friction=None, kpar=None, gravity=None):
    """The case with density 0 (no drag) and optionally changed resistance."""
    case = copy.deepcopy(case)
    case["atmosphere"]["density"] = 0.0
    for s in case["parachute"]["sections"]:
        if friction is not None:
            s["friction"] = friction
        if kpar is not None:
            s["pressure_parameter"] = kpar
    if gravity is not None:
        case["planet"]["gravity"] = gravity
    return case


def dense_grid(result, n=2001):
    """(t, y, section_index, burning) on a grid of each segment, ends included."""
    for seg in result["solutions"]:
        ta, tb = seg["t_start"], seg["t_end"]
        if not tb > ta:
            continue
        t = np.linspace(ta, tb, n)
        yield t, seg["sol"](t), seg["section_index"], seg["burning"]


def bag_mass(case, system, t):
    """m_b plus the drogue or rocket mass (independent of the reference)."""
    m = case["bag"]["mass"]
    if system == "drogue":
        m += case["drogue"]["mass"]
    elif system == "rocket":
        r = case["rocket"]
        m0 = r["total_impulse"] / (r["mass_fraction"] * r["specific_impulse"] * G0)
        t_b = r["total_impulse"] / r["thrust"]
        m += m0 - r["thrust"] / (r["specific_impulse"] * G0) * np.minimum(t, t_b)
    return m


def unfurled_mass(case, x):
    """m_u(x) by direct summation over sections."""
    x = np.asarray(x, dtype=float)
    m_u = np.zeros_like(x)
    start = 0.0
    for s in case["parachute"]["sections"]:
        frac = np.clip((x - start) / s["length"], 0.0, 1.0)
        m_u = m_u + s["mass"] * frac
        start += s["length"]
    return m_u


def momentum(case, system, t, y):
    """P = (m_v + m_u) v + m_e (v - xdot), appendix A."""
    x, xdot, v, _ = y
    m_u = unfurled_mass(case, x)
    m_p = sum(s["mass"] for s in case["parachute"]["sections"])
    m_e = m_p - m_u + bag_mass(case, system, t)
    return (case["vehicle"]["mass"] + m_u) * v + m_e * (v - xdot)


# --------------------------------------------------------------------------------
# closed form


def _closed_form_case(sections):
    case = vacuum(default_case(), friction=0.0, kpar=0.0)
    case["parachute"]["sections"] = [
        dict(name=f"s{i}", length=L, mass=M, friction=0.0, pressure_parameter=0.0)
        for i, (L, M) in enumerate(sections)
    ]
    return case


def test_closed_form_uniform_section():
    """xdot(x) = xdot0 m_v/(m_v + m' x), t(x) = (x + m' x^2/(2 m_v))/xdot0."""
    L, M = 42.0, 27.0
    case = _closed_form_case([(L, M)])
    m_v = case["vehicle"]["mass"]
    xdot0 = case["mortar"]["ejection_velocity"]
    mp = M / L
    r = reference_simulate(case, "mortar")

    t_exact = (L + mp * L**2 / (2 * m_v)) / xdot0
    rate_exact = xdot0 * m_v / (m_v + mp * L)
    assert r["status"] == "full_stretch"
    assert r["deployed_length"] == L
    assert r["deployment_time"] == pytest.approx(t_exact, rel=1e-9)
    assert r["rate_at_end"] == pytest.approx(rate_exact, rel=1e-9)

    # vehicle speed from momentum conservation
    v0 = case["flight"]["velocity"]
    m_b = case["bag"]["mass"]
    p0 = m_v * v0 + (M + m_b) * (v0 - xdot0)
    v_end = (p0 + m_b * rate_exact) / (m_v + M + m_b)
    assert r["vehicle_velocity_at_end"] == pytest.approx(v_end, rel=1e-11)

    # the whole trajectory, and T_V = m' xdot^2 m_v/(m_v + m_u)
    for t, y, k, burning in dense_grid(r, 501):
        x, xdot = y[0], y[1]
        np.testing.assert_allclose(xdot, xdot0 * m_v / (m_v + mp * x), rtol=1e-9)
        np.testing.assert_allclose(
            t, (x + mp * x**2 / (2 * m_v)) / xdot0, rtol=1e-9, atol=1e-12
        )
        tv = tension_at_vehicle(case, "mortar", t, y, k, burning)
        np.testing.assert_allclose(tv, mp * xdot**2 * m_v / (m_v + mp * x), rtol=1e-12)
    # T_V falls monotonically: its minimum is at full stretch
    assert r["min_tension"] == pytest.approx(
        mp * rate_exact**2 * m_v / (m_v + M), rel=1e-9
    )
    assert r["min_tension_time"] == pytest.approx(t_exact, rel=1e-9)


def test_closed_form_three_sections():
    """(m_v + m_u) xdot is constant; t(x) = (m_v x + int_0^x m_u)/(m_v xdot0)."""
    sections = [(20.0, 4.0), (10.0, 1.0), (12.0, 22.0)]
    case = _closed_form_case(sections)
    m_v = case["vehicle"]["mass"]
    xdot0 = case["mortar"]["ejection_velocity"]
    r = reference_simulate(case, "mortar")
    assert r["status"] == "full_stretch"
    assert [s[2] for s in r["segments"]] == [0, 1, 2]

    X, m_before, integral = 0.0, 0.0, 0.0
    for (L, M), seg in zip(sections, r["segments"], strict=True):
        X += L
        integral += m_before * L + M * L / 2
        m_before += M
        assert seg[1] == pytest.approx((m_v * X + integral) / (m_v * xdot0), rel=1e-9)
    assert r["rate_at_end"] == pytest.approx(xdot0 * m_v / (m_v + m_before), rel=1e-9)


# --------------------------------------------------------------------------------
# momentum


@pytest.mark.parametrize(
    ("system", "sections", "gamma", "gravity"),
    [
        ("mortar", None, 0.0, 9.80665),
        ("mortar", 3, 25.0, 0.0),
        ("drogue", 3, 0.0, 3.71),
        ("drogue", 3, -40.0, 0.0),
    ],
)
def test_momentum_conserved_without_external_forces(system, sections, gamma, gravity):
    case = vacuum(default_case(), gravity=gravity)
    case["flight"]["flight_path_angle"] = gamma
    case["atmosphere"]["pressure"] = 600.0
    if sections == 3:
        case["parachute"]["sections"] = [
            dict(
                name="lines",
                length=25.0,
                mass=4.0,
                friction=20.0,
                pressure_parameter=0.05,
            ),
            dict(
                name="skirt",
                length=5.0,
                mass=3.0,
                friction=45.0,
                pressure_parameter=0.2,
            ),
            dict(
                name="canopy",
                length=12.0,
                mass=20.0,
                friction=60.0,
                pressure_parameter=0.1,
            ),
        ]
    if system == "drogue":
        case["drogue"]["initial_rate"] = 30.0
        case["drogue"]["mass"] = 2.5
    r = reference_simulate(case, system)
    assert r["status"] == "full_stretch"
    p0 = momentum(
        case,
        system,
        0.0,
        np.array(
            [0.0, r["solutions"][0]["y_start"][1], case["flight"]["velocity"], 0.0]
        ),
    )
    scale = abs(p0)
    for t, y, _, _ in dense_grid(r, 301):
        np.testing.assert_allclose(
            momentum(case, system, t, y), p0, rtol=0, atol=1e-9 * scale
        )
    end = momentum(
        case,
        system,
        r["deployment_time"],
        np.array(
            [r["deployed_length"], r["rate_at_end"], r["vehicle_velocity_at_end"], 0.0]
        ),
    )
    assert end == pytest.approx(p0, rel=1e-9)
    # the resistance really acted: the rate at the end is below the no-resistance one
    free = reference_simulate(vacuum(case, friction=0.0, kpar=0.0), system)
    assert r["rate_at_end"] < 0.9 * free["rate_at_end"]


def test_rocket_momentum_balance():
    """dP/dt = -F_T - mdot (v - xdot) while burning, 0 after (no drag, no gravity)."""
    case = vacuum(default_case(), gravity=0.0)
    rk = case["rocket"]
    r = reference_simulate(case, "rocket")
    assert r["status"] == "full_stretch"
    t_b = rk["total_impulse"] / rk["thrust"]
    mdot = rk["thrust"] / (rk["specific_impulse"] * G0)
    y0 = np.array([0.0, rk["initial_rate"], case["flight"]["velocity"], 0.0])
    p0 = momentum(case, "rocket", 0.0, y0)

    exhaust = 0.0
    for seg in r["solutions"]:
        if seg["burning"]:
            exhaust += quad(
                lambda s, sol=seg["sol"]: sol(s)[2] - sol(s)[1],
                seg["t_start"],
                seg["t_end"],
                epsabs=1e-12,
                epsrel=1e-13,
            )[0]
    expected = p0 - rk["thrust"] * t_b - mdot * exhaust
    for t, y, _, burning in dense_grid(r, 201):
        if not burning:
            np.testing.assert_allclose(
                momentum(case, "rocket", t, y), expected, rtol=1e-9
            )


# --------------------------------------------------------------------------------
# events


def test_stall_during_run():
    case = default_case()
    case["mortar"]["ejection_velocity"] = 6.0
    for s in case["parachute"]["sections"]:
        s["friction"] = 2000.0
    r = reference_simulate(case, "mortar")
    assert r["status"] == "stall"
    assert abs(r["rate_at_end"]) < 1e-9
    assert 0.0 < r["deployed_length"] < 30.0
    assert 0.0 < r["deployment_time"] < case["simulation"]["time_limit"]
    # the rate was positive all along before the stall
    for _, y, _, _ in dense_grid(r, 501):
        assert np.all(y[1][:-1] > 0)


def test_stall_of_drogue_too_small():
    case = default_case()
    case["drogue"]["drag_area"] = 0.05
    r = reference_simulate(case, "drogue")
    assert r["status"] == "stall"
    assert abs(r["rate_at_end"]) < 1e-9
    assert r["deployed_length"] < total_length(case)


def test_stall_at_time_zero():
    case = default_case()
    case["mortar"]["ejection_velocity"] = 0.0
    r = reference_simulate(case, "mortar")
    assert r["status"] == "stall"
    assert r["deployment_time"] == 0.0
    assert r["deployed_length"] == 0.0
    # T_V at t = 0: x = 0, m_u = 0, xdot = 0 -> T_V = F_fr
    assert r["min_tension"] == pytest.approx(30.0, rel=1e-14)
    # a rocket at rest is not stalled: its thrust accelerates the bag
    assert reference_simulate(case, "rocket")["status"] == "full_stretch"


def test_time_limit():
    case = default_case()
    case["simulation"]["time_limit"] = 0.5
    r = reference_simulate(case, "mortar")
    assert r["status"] == "time_limit"
    assert r["deployment_time"] == 0.5
    assert 0.0 < r["deployed_length"] < 30.0 and r["rate_at_end"] > 0


def test_rocket_burnout_is_a_segment_boundary():
    case = default_case()
    rk = case["rocket"]
    t_b = rk["total_impulse"] / rk["thrust"]
    r = reference_simulate(case, "rocket")
    assert r["status"] == "full_stretch"
    assert r["deployment_time"] > t_b  # burnout mid-deployment
    segs = r["segments"]
    assert segs[0] == (0.0, t_b, 0, True)
    assert segs[1][0] == t_b and segs[1][3] is False and segs[1][2] == 0
    assert all(not s[3] for s in segs[1:])
    # burnout really changes the motion: xddot jumps by F_T / m_e at t_b
    seg0, seg1 = r["solutions"][0], r["solutions"][1]
    y = seg0["y_end"]
    a_on = derivatives(case, "rocket", t_b, y, 0, True)[1]
    a_off = derivatives(case, "rocket", t_b, y, 0, False)[1]
    m_u = unfurled_mass(case, y[0])
    m_e = 27.0 - m_u + bag_mass(case, "rocket", t_b)
    assert a_on - a_off == pytest.approx(rk["thrust"] / m_e, rel=1e-12)
    np.testing.assert_array_equal(seg1["y_start"], y)


def test_rocket_burning_whole_run():
    """Burnout after full stretch, or after the time limit: one burning phase."""
    case = default_case()
    case["rocket"]["total_impulse"] = 15000.0  # t_b = 5 s > deployment time
    r = reference_simulate(case, "rocket")
    assert r["status"] == "full_stretch"
    assert r["deployment_time"] < 5.0
    assert all(s[3] for s in r["segments"])
    case["simulation"]["time_limit"] = 0.2
    r = reference_simulate(case, "rocket")
    assert r["status"] == "time_limit"
    assert r["segments"] == [(0.0, 0.2, 0, True)]


def test_rocket_too_weak_stalls_at_time_zero():
    """F_T / m_e below the vehicle's deceleration: the bag never leaves."""
    case = default_case()
    case["rocket"]["thrust"] = 300.0
    r = reference_simulate(case, "rocket")
    assert r["status"] == "stall" and r["deployment_time"] == 0.0
    assert derivatives(case, "rocket", 0.0, [0.0, 0.0, 450.0, 40000.0], 0, True)[1] <= 0


def test_section_boundaries_exact():
    case = default_case()
    for system in SYSTEMS:
        r = reference_simulate(case, system)
        segs = r["segments"]
        for a, b in zip(segs[:-1], segs[1:], strict=True):
            assert a[1] == b[0]
        for seg in r["solutions"]:
            # dense output agrees with the recorded end state
            np.testing.assert_allclose(
                seg["sol"](seg["t_end"]), seg["y_end"], rtol=1e-13, atol=1e-12
            )
        ends = [s["y_end"][0] for s in r["solutions"] if not s["burning"]]
        assert ends == [30.0, 42.0]


# --------------------------------------------------------------------------------
# accuracy


@pytest.mark.parametrize("system", SYSTEMS)
def test_converged_and_agrees_with_other_integrators(system):
    case = default_case()
    ref = reference_simulate(case, system)
    fine = reference_simulate(case, system, rtol=1e-13, atol=1e-14)
    radau = reference_simulate(case, system, rtol=1e-11, atol=1e-12, method="Radau")
    for key in (
        "deployment_time",
        "rate_at_end",
        "vehicle_velocity_at_end",
        "min_tension",
    ):
        assert ref[key] == pytest.approx(fine[key], rel=1e-9, abs=1e-9), key
        assert ref[key] == pytest.approx(radau[key], rel=1e-7, abs=1e-7), key


def test_flight_path_angle_and_gravity():
    case = default_case()
    case["flight"]["flight_path_angle"] = 30.0
    r = reference_simulate(case, "drogue")
    assert r["status"] == "full_stretch"
    # h(t) - h0 = sin(gamma) int v dt
    climb = sum(
        quad(
            lambda s, sol=seg["sol"]: sol(s)[2],
            seg["t_start"],
            seg["t_end"],
            epsabs=1e-10,
            epsrel=1e-13,
        )[0]
        for seg in r["solutions"]
    )
    assert r["altitude_at_end"] - 40000.0 == pytest.approx(0.5 * climb, rel=1e-10)
    # climbing against gravity slows the vehicle more than level flight
    level = reference_simulate(default_case(), "drogue")
    assert r["vehicle_velocity_at_end"] < level["vehicle_velocity_at_end"]


def test_atmosphere_callables_override():
    case = default_case()
    case["atmosphere"] = {"model": "us1976"}
    with pytest.raises(ValueError):
        reference_simulate(case, "mortar")
    r = reference_simulate(
        case,
        "mortar",
        density=lambda h: 0.004 + 0 * np.asarray(h),
        pressure=lambda h: 287.0 + 0 * np.asarray(h),
    )
    base = reference_simulate(default_case(), "mortar")
    assert r["deployment_time"] == pytest.approx(base["deployment_time"], rel=1e-13)


# --------------------------------------------------------------------------------
# the default case


def _brute_min_tension(case, system, r, n=20001):
    best = (math.inf, None)
    for t, y, k, burning in dense_grid(r, n):
        tv = tension_at_vehicle(case, system, t, y, k, burning)
        i = int(np.argmin(tv))
        if tv[i] < best[0]:
            best = (float(tv[i]), float(t[i]))
    return best


@pytest.mark.parametrize("system", SYSTEMS)
def test_default_case(system):
    case = default_case()
    r = reference_simulate(case, system)
    print(
        f"\n{system:>6}: status={r['status']} deployment_time={r['deployment_time']:.12g} s "
        f"rate_at_end={r['rate_at_end']:.12g} m/s "
        f"v_end={r['vehicle_velocity_at_end']:.12g} m/s "
        f"min_tension={r['min_tension']:.12g} N at t={r['min_tension_time']:.12g} s"
    )
    assert r["status"] == "full_stretch"
    assert r["deployed_length"] == total_length(case)
    assert r["rate_at_end"] > 0
    assert 0 < r["deployment_time"] < case["simulation"]["time_limit"]
    assert r["vehicle_velocity_at_end"] < case["flight"]["velocity"]

    # min_tension: at least as low as a brute-force scan, and not much lower
    brute, brute_t = _brute_min_tension(case, system, r)
    scale = max(1.0, abs(brute))
    assert r["min_tension"] <= brute + 1e-12 * scale
    assert brute - r["min_tension"] < 1e-6 * scale
    assert r["min_tension_time"] == pytest.approx(brute_t, abs=1e-3)
    # and its value is T_V at its time
    for seg in r["solutions"]:
        if seg["t_start"] <= r["min_tension_time"] <= seg["t_end"]:
            tv = tension_at_vehicle(
                case,
                system,
                r["min_tension_time"],
                seg["sol"](r["min_tension_time"]),
                seg["section_index"],
                seg["burning"],
            )
            if abs(tv - r["min_tension"]) < 1e-9 * scale:
                break
    else:
        raise AssertionError("min_tension is not T_V at min_tension_time")

    # eq. (4) agrees with eq. (3): T_V = -m_v (vdot + g sin gamma) - (CDA)_v q
    for t, y, k, burning in dense_grid(r, 101):
        tv = tension_at_vehicle(case, system, t, y, k, burning)
        vdot = np.array(
            [
                derivatives(case, system, ti, yi, k, burning)[2]
                for ti, yi in zip(t, y.T, strict=True)
            ]
        )
        q = 0.5 * case["atmosphere"]["density"] * y[2] ** 2
        eq3 = -case["vehicle"]["mass"] * vdot - case["vehicle"]["drag_area"] * q
        np.testing.assert_allclose(tv, eq3, rtol=1e-10, atol=1e-9)


def test_interior_minimum_refined():
    """A run whose T_V minimum is interior: the refinement lands on the tangency."""
    case = default_case()
    case["parachute"]["sections"] = case["parachute"]["sections"][1:]  # canopy only
    r = reference_simulate(case, "drogue")
    assert r["status"] == "full_stretch"
    (seg,) = r["solutions"]
    t0, t_min = r["min_tension_time"], r["min_tension"]
    assert seg["t_start"] + 0.1 < t0 < seg["t_end"] - 0.1

    def tv(s):
        return float(
            tension_at_vehicle(
                case, "drogue", s, seg["sol"](s), seg["section_index"], seg["burning"]
            )
        )

    brute, brute_t = _brute_min_tension(case, "drogue", r, n=100001)
    assert t_min <= brute + 1e-12 * abs(brute)
    assert brute - t_min < 1e-9 * abs(brute)
    assert t0 == pytest.approx(brute_t, abs=2 * (seg["t_end"] - seg["t_start"]) / 1e5)
    h = 1e-4
    assert tv(t0 - h) > t_min and tv(t0 + h) > t_min
    slope = (tv(t0 + h) - tv(t0 - h)) / (2 * h)
    curvature = (tv(t0 + h) - 2 * t_min + tv(t0 - h)) / h**2
    assert abs(slope) < 1e-6 * curvature
