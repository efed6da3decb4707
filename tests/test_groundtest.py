"""The vertical ground test (appendix C): simulation against an independent scipy
model of eq. (C1), eq. (C2), the two-point solution (C4)-(C5) with both roots, and the
least-squares identification of F_fr and K with its uncertainty."""

import tomllib
from pathlib import Path

import numpy as np
import pytest
from helpers import deployjax_json
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

import deployjax as dj
from deployjax.internal import MeasurementError, read_measurements

GROUND_CASE = Path(dj.__file__).parent / "cases" / "ground_test.toml"
G0 = 9.80665


def _ground_dict():
    return tomllib.loads(GROUND_CASE.read_text())


def _reference_ground_test(d, system="mortar", segments=None):
    """Eq. (C1) integrated with DOP853, restarted at each section end and burnout.
    With a list ``segments``, each integration piece is appended to it as
    ``(section index, t_start, t_end, dense solution)``."""
    rho, p = d["atmosphere"]["density"], d["atmosphere"]["pressure"]
    g = d["planet"]["gravity"]
    sections = d["parachute"]["sections"]
    bag = d["bag"]
    ends = np.cumsum([s["length"] for s in sections])
    total = sum(s["mass"] for s in sections)
    if system == "rocket":
        r = d["rocket"]
        burn = r["total_impulse"] / r["thrust"]
        m0 = r["total_impulse"] / (r["mass_fraction"] * r["specific_impulse"] * G0)
        flow = r["thrust"] / (r["specific_impulse"] * G0)
        drag_area = bag["drag_area"] + r["drag_area"]
        rate0 = r["initial_rate"]
    else:
        burn, m0, flow, drag_area = 0.0, 0.0, 0.0, bag["drag_area"]
        rate0 = d["mortar"]["ejection_velocity"]

    def rhs(t, y, k, burning):
        s = sections[k]
        start = ends[k] - s["length"]
        unfurled = sum(q["mass"] for q in sections[:k]) + s["mass"] / s["length"] * (
            y[0] - start
        )
        exit_mass = total - unfurled + bag["mass"] + m0 - flow * min(t, burn)
        kr = s["pressure_parameter"] * y[1]
        resistance = s["friction"] + p * bag["area"] * kr / (1 + kr)
        thrust = d["rocket"]["thrust"] if burning else 0.0
        accel = (
            thrust / exit_mass
            - g
            - (resistance + 0.5 * rho * y[1] ** 2 * drag_area) / exit_mass
        )
        return [y[1], accel]

    t, y, k, burning = 0.0, [0.0, rate0], 0, system == "rocket"
    while True:
        t_end = min(burn, 20.0) if burning else 20.0
        boundary = lambda t, y, *a, end=ends[k]: end - y[0]  # noqa: E731
        stall = lambda t, y, *a: y[1]  # noqa: E731
        boundary.terminal = stall.terminal = True
        boundary.direction = stall.direction = -1
        sol = solve_ivp(
            rhs,
            (t, t_end),
            y,
            args=(k, burning),
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
            events=(boundary, stall),
            dense_output=segments is not None,
        )
        if segments is not None:
            segments.append((k, t, sol.t[-1], sol.sol))
        t, y = sol.t[-1], sol.y[:, -1]
        if sol.status == 1 and len(sol.t_events[1]):
            return "stall", t, y
        if sol.status == 1:
            if k == len(sections) - 1:
                return "full_stretch", t, y
            k, y = k + 1, [ends[k], y[1]]
        elif burning:
            burning = False
        else:
            return "time_limit", t, y


def _rocket_ground_dict():
    d = _ground_dict()
    d["deployment"]["system"] = "rocket"
    d["rocket"] = {
        "total_impulse": 2500.0,
        "thrust": 5000.0,
        "specific_impulse": 200.0,
        "mass_fraction": 0.5,
        "drag_area": 0.01,
        "wake_factor": 0.5,
        "initial_rate": 0.0,
    }
    return d


@pytest.mark.parametrize("system", ["mortar", "rocket"])
def test_ground_test_matches_reference(system):
    d = _rocket_ground_dict() if system == "rocket" else _ground_dict()
    status, t_end, y_end = _reference_ground_test(d, system)
    result = dj.simulate_ground_test(dj.case_from_dict(d))
    assert dj.status_name(result.status) == status == "full_stretch"
    np.testing.assert_allclose(result.deployment_time, t_end, rtol=1e-6)
    np.testing.assert_allclose(result.rate_at_end, y_end[1], rtol=1e-5)
    assert float(result.vehicle_velocity_at_end) == 1.0  # the vehicle does not move


def test_ground_test_stall_matches_reference():
    d = _ground_dict()
    d["mortar"]["ejection_velocity"] = 30.0
    status, t_end, y_end = _reference_ground_test(d)
    result = dj.simulate_ground_test(dj.case_from_dict(d))
    assert status == dj.status_name(result.status) == "stall"
    np.testing.assert_allclose(result.deployment_time, t_end, rtol=1e-6)
    np.testing.assert_allclose(result.deployed_length, y_end[0], rtol=1e-6)


def _reference_ground_tension(d, k, rate, x):
    """T_V of the ground test written out by hand: eq. (4) with the vehicle held
    (dv_v/dt = 0) and the lines vertical (gamma = 90 deg), T_V = m' xdot^2 + F_re +
    m_u g, in section ``k`` (N)."""
    sections = d["parachute"]["sections"]
    start = sum(s["length"] for s in sections[:k])
    density = sections[k]["mass"] / sections[k]["length"]
    unfurled = sum(s["mass"] for s in sections[:k]) + density * (x - start)
    kr = sections[k]["pressure_parameter"] * rate
    resistance = sections[k]["friction"] + (
        d["atmosphere"]["pressure"] * d["bag"]["area"] * kr / (1 + kr)
    )
    return density * rate**2 + resistance + unfurled * d["planet"]["gravity"]


def _reference_ground_minimum(d, segments):
    """(min T_V, its time) over the reference run: a grid scan of each piece refined
    by Brent's method."""
    best = (np.inf, np.nan)
    for k, t0, t1, sol in segments:
        if not t1 > t0:
            continue
        grid = np.linspace(t0, t1, 4001)
        tension = _reference_ground_tension(d, k, sol(grid)[1], sol(grid)[0])
        i = int(np.argmin(tension))
        if tension[i] < best[0]:
            best = (float(tension[i]), float(grid[i]))
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
        refined = minimize_scalar(
            lambda t, k=k, sol=sol: _reference_ground_tension(
                d, k, sol(t)[1], sol(t)[0]
            ),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-13},
        )
        if refined.fun < best[0]:
            best = (float(refined.fun), float(refined.x))
    return best


@pytest.mark.parametrize("system", ["mortar", "rocket", "mortar stall"])
def test_ground_test_line_tension_matches_reference(system):
    """The tension at the (fixed) vehicle through the ground test, its minimum and
    when it occurs, against the scipy model and T_V written out by hand."""
    d = _rocket_ground_dict() if system == "rocket" else _ground_dict()
    if system == "mortar stall":
        d["mortar"]["ejection_velocity"] = 30.0
    segments = []
    status, _, _ = _reference_ground_test(d, system.split()[0], segments)
    minimum, minimum_time = _reference_ground_minimum(d, segments)
    result = dj.simulate_ground_test(dj.case_from_dict(d))
    assert dj.status_name(result.status) == status
    # Measured: 3e-9 (relative) and 3e-9 s; along the run 4e-8.
    np.testing.assert_allclose(result.min_tension, minimum, rtol=1e-7)
    np.testing.assert_allclose(result.min_tension_time, minimum_time, atol=1e-7)
    # Along the run, inside each section (both sides of a section end appear
    # there, at the same time, with different tensions).
    history = result.history()
    checked = 0
    for k, t0, t1, sol in segments:
        inside = (history["t"] > t0 + 1e-6) & (history["t"] < t1 - 1e-6)
        times = history["t"][inside]
        x, rate = sol(times)
        expected = _reference_ground_tension(d, k, rate, x)
        np.testing.assert_allclose(history["tension"][inside], expected, rtol=4e-7)
        checked += int(inside.sum())
    assert checked >= 5


def test_drogue_ground_test_is_refused():
    with pytest.raises(ValueError, match="drogue"):
        dj.simulate_ground_test(dj.default_case("drogue"))


def test_local_derivatives_of_a_smooth_record_by_hand():
    # x = sin(7 t) + 0.3 t^2 at 1 kHz (no polynomial, so a window off its point, of
    # another width or another coefficient shows): value, rate and acceleration
    # against the closed forms, away from the ends (half a window) where each
    # window is centred, and everywhere. Measured: 2.1e-7 m, 7.9e-7 m/s and
    # 2.7e-2 m/s^2 inside; 2.2e-7, 2.2e-4 and 8.8e-2 with the ends.
    t = np.arange(0.0, 1.0, 1e-3)
    x = np.sin(7.0 * t) + 0.3 * t**2
    value, rate, acceleration = dj.local_derivatives(t, x)
    errors = (
        np.abs(value - x),
        np.abs(rate - (7.0 * np.cos(7.0 * t) + 0.6 * t)),
        np.abs(acceleration - (-49.0 * np.sin(7.0 * t) + 0.6)),
    )
    inside = slice(12, -12)
    for error, bound_inside, bound in zip(
        errors, (4e-7, 2e-6, 5e-2), (4e-7, 4e-4, 0.15), strict=True
    ):
        assert error[inside].max() < bound_inside
        assert error.max() < bound


def _synthetic(case, rate=1000.0):
    end = float(dj.simulate_ground_test(case).deployment_time)
    times = np.arange(0.0, end, 1.0 / rate)
    state = np.asarray(dj.simulate_ground_test(case, sample_times=times).samples.state)
    return times, state[:, 0], state[:, 1]


def _resistance(section, rate, pressure=101325.0, area=0.2):
    kr = section["pressure_parameter"] * rate
    return section["friction"] + pressure * area * kr / (1 + kr)


@pytest.mark.parametrize("system", ["mortar", "rocket"])
def test_eq_c2_recovers_the_resistance(system):
    d = _ground_dict()
    # Tight tolerance: the synthetic record is interpolated between solver steps, and
    # eq. (C2) differentiates it twice.
    d["simulation"].update(rtol=1e-11, atol=1e-11, max_steps=4096)
    # The rocket burns out during the record (0.1 s): thrust and mass jump there.
    d["rocket"] = {
        "total_impulse": 150.0,
        "thrust": 1500.0,
        "specific_impulse": 200.0,
        "mass_fraction": 0.5,
        "drag_area": 0.01,
        "wake_factor": 0.5,
        "initial_rate": 0.0,
    }
    case = dj.case_from_dict(d, system=system)
    times, x, _ = _synthetic(case, rate=2000.0)
    if system == "rocket":
        assert times[-1] > 0.2
    rate, resistance = dj.resistance_from_motion(case, times, x, window=15)
    # Away from the burnout, where the differentiated record has a kink.
    steady = np.abs(times - 0.1) > 15 / 2000.0
    for k, section in enumerate(d["parachute"]["sections"]):
        end = sum(s["length"] for s in d["parachute"]["sections"][: k + 1])
        start = end - section["length"]
        inside = (x > start + 1.0) & (x < end - 1.0) & steady  # away from the jumps
        expected = _resistance(section, rate[inside])
        np.testing.assert_allclose(resistance[inside], expected, rtol=2e-3)


def test_two_point_solution_both_roots():
    friction, k_true = 40.0, 3e-4
    section = {"friction": friction, "pressure_parameter": k_true}
    rate_1, rate_2, rate_3 = 50.0, 20.0, 35.0
    f1, f2, f3 = (_resistance(section, r) for r in (rate_1, rate_2, rate_3))
    solution = dj.two_point_solution(rate_1, rate_2, f1, f2, 101325.0, 0.2)
    assert solution.real
    report, other = solution.report_root, solution.other_root
    # K sqrt(xdot1 xdot2) = 0.0095 < 1: the report's root is the true one.
    assert report.pressure_parameter == pytest.approx(k_true, rel=1e-9)
    assert report.friction == pytest.approx(friction, rel=1e-9)
    assert report.physical
    # The roots' product is 1 / (xdot1 xdot2) ...
    assert report.pressure_parameter * other.pressure_parameter == pytest.approx(
        1.0 / (rate_1 * rate_2), rel=1e-9
    )
    # ... both reproduce both points exactly ...
    for root in (report, other):
        for rate, f in ((rate_1, f1), (rate_2, f2)):
            assert solution.residual(root, rate, f, 101325.0, 0.2) == pytest.approx(
                0.0, abs=1e-6
            )
    # ... and a third point tells them apart.
    assert abs(solution.residual(report, rate_3, f3, 101325.0, 0.2)) < 1e-6
    assert abs(solution.residual(other, rate_3, f3, 101325.0, 0.2)) > 1.0


def test_two_point_solution_when_the_other_root_is_true():
    # A vent-less bag with K xdot >> 1: the pressure force is nearly saturated and the
    # root printed in the report is not the one that generated the data.
    section = {"friction": 10.0, "pressure_parameter": 0.5}
    f1, f2 = _resistance(section, 40.0, 1000.0), _resistance(section, 10.0, 1000.0)
    solution = dj.two_point_solution(40.0, 10.0, f1, f2, 1000.0, 0.2)
    assert solution.other_root.pressure_parameter == pytest.approx(0.5, rel=1e-9)
    assert solution.report_root.pressure_parameter == pytest.approx(
        1 / (400 * 0.5), rel=1e-9
    )


@pytest.mark.parametrize("friction", [-0.5, 0.0])
def test_two_point_root_with_friction_at_the_edge_of_physical(friction):
    # A root is physical when K >= 0 and F_fr >= 0: data made with F_fr = -0.5 N
    # (a bag whose measured resistance sits below the pressure term, e.g. a
    # calibration offset) has a true root that is not physical; F_fr = 0 is.
    section = {"friction": friction, "pressure_parameter": 3e-4}
    f1, f2 = _resistance(section, 50.0), _resistance(section, 20.0)
    solution = dj.two_point_solution(50.0, 20.0, f1, f2, 101325.0, 0.2)
    root = solution.report_root
    assert root.pressure_parameter == pytest.approx(3e-4, rel=1e-9)
    assert root.friction == pytest.approx(friction, abs=1e-6)
    assert root.physical is (friction >= 0.0)


def test_two_point_double_root_with_zero_friction():
    # Data of F_fr = 0, K = 0.5 at rates 4 and 1 m/s with p_inf A_b = 3 N (exact in
    # binary): F_re = 3 K x / (1 + K x) = 2 N and 1 N. K sqrt(x1 x2) = 1, so the two
    # roots of eq. (C5) coincide: b = -1/2 and the discriminant b^2 - 1/(x1 x2) is
    # exactly 0. Both roots are K = 0.5 with F_fr = 0 (eq. C4) exactly, a physical
    # root (K >= 0, F_fr >= 0: the edge belongs to the physical side).
    solution = dj.two_point_solution(4.0, 1.0, 2.0, 1.0, 6.0, 0.5)
    assert solution.real
    for root in (solution.report_root, solution.other_root):
        assert root.pressure_parameter == 0.5
        assert root.friction == 0.0
        assert root.physical


def test_two_points_that_no_root_reproduces():
    # Rates 4 and 1 m/s, p_inf A_b = 5 N, F_re = 4 N and 1 N: b = (5 - 5/3 * 3) / 8
    # = 0 and the discriminant is -1/(x1 x2) = -0.25 (eq. C5 has complex roots; no
    # F_fr, K of eq. (8) reproduces both points).
    solution = dj.two_point_solution(4.0, 1.0, 4.0, 1.0, 10.0, 0.5)
    assert not solution.real
    for root in (solution.report_root, solution.other_root):
        assert np.isnan(root.pressure_parameter) and np.isnan(root.friction)
        assert not root.physical


def test_two_point_solution_refuses_equal_points():
    with pytest.raises(ValueError):
        dj.two_point_solution(10.0, 10.0, 5.0, 6.0, 1e5, 0.2)


def test_least_squares_fit_recovers_parameters_within_two_sigma():
    """1 cm position noise at 1 kHz: over several noise draws the true F_fr and K of
    both sections fall inside the reported 2-sigma intervals in most trials."""
    d = _ground_dict()
    truth = dj.case_from_dict(d)
    times, x, _ = _synthetic(truth)
    guess = dj.set_parameters(
        truth,
        {
            "parachute.sections[0].friction": 45.0,
            "parachute.sections[1].friction": 40.0,
            "parachute.sections[0].pressure_parameter": 2.6e-4,
            "parachute.sections[1].pressure_parameter": 3.0e-4,
        },
    )
    true_values = [
        (s["friction"], s["pressure_parameter"]) for s in d["parachute"]["sections"]
    ]
    inside = total = 0
    errors = []
    for seed in range(8):
        noisy = x + np.random.default_rng(seed).normal(0.0, 0.01, len(x))
        fit = dj.fit_resistance(guess, times, noisy)
        assert fit.converged
        assert len(fit.sections) == 2 and fit.points == len(x)
        assert fit.residual_rms == pytest.approx(0.01, rel=0.1)
        for section, (friction, k) in zip(fit.sections, true_values, strict=True):
            for value, std, true in (
                (section.friction, section.friction_std, friction),
                (section.pressure_parameter, section.pressure_parameter_std, k),
            ):
                assert std > 0
                total += 1
                inside += abs(value - true) <= 2 * std
                errors.append((value - true) / std)
    assert inside >= 0.8 * total, (inside, total)
    # Standardised errors have roughly unit spread: the errors are honest.
    assert 0.5 < np.std(errors) < 1.6


def test_fit_with_rates_and_uncovered_section():
    d = _ground_dict()
    d["mortar"]["ejection_velocity"] = 36.0  # stalls inside the canopy? check below
    truth = dj.case_from_dict(d)
    result = dj.simulate_ground_test(truth)
    times, x, rate = _synthetic(truth)
    rng = np.random.default_rng(3)
    fit = dj.fit_resistance(
        truth,
        times,
        x + rng.normal(0, 0.01, len(x)),
        rate + rng.normal(0, 0.05, len(x)),
    )
    covered = [s.index for s in fit.sections]
    expected = [
        i
        for i, start in enumerate([0.0, 30.0])
        if start < float(result.deployed_length)
    ]
    assert covered == expected
    assert fit.rate_residual_rms == pytest.approx(0.05, rel=0.15)
    s0 = fit.sections[0]
    assert abs(s0.friction - 30.0) < 3 * s0.friction_std


@pytest.mark.slow  # 43 Levenberg-Marquardt steps from the far start: about 40 s
def test_a_fit_started_near_zero_reports_that_it_stalled():
    # Levenberg-Marquardt on log F_fr and log K: from 1e-3 N and 1e-7 s/m, far below
    # the record's 30 and 60 N, 2e-4 and 4e-4 s/m, the gradient with respect to
    # log F_fr vanishes and K absorbs the resistance; the solver meets its
    # tolerance there. One Gauss-Newton step in F_fr itself would multiply it by
    # about 6e4 (measured): not a minimum, and the fit says so.
    d = _ground_dict()
    truth = dj.case_from_dict(d)
    times, x, _ = _synthetic(truth)
    guess = dj.set_parameters(
        truth,
        {
            f"parachute.sections[{i}].{key}": value
            for i in (0, 1)
            for key, value in (("friction", 1e-3), ("pressure_parameter", 1e-7))
        },
    )
    fit = dj.fit_resistance(guess, times, x)
    assert fit.stalled and not fit.converged
    assert all(s.friction < 0.01 for s in fit.sections)  # where it stopped
    assert fit.to_json()["stalled"] is True
    assert "stopped short of a minimum" in fit.text("ground test", "x.csv")
    # A start of 0 is refused: the fit works on the logarithms.
    zero = dj.set_parameters(truth, {"parachute.sections[1].pressure_parameter": 0.0})
    with pytest.raises(
        dj.CaseError, match=r"parachute\.sections\[1\]\.pressure_parameter: the fit's"
    ):
        dj.fit_resistance(zero, times, x)


def test_resistance_from_motion_differentiates_over_25_points_by_default():
    # The documented default window of eq. (C2)'s local derivatives.
    case = dj.case_from_dict(_ground_dict())
    times, x, _ = _synthetic(case)
    default = dj.resistance_from_motion(case, times, x)
    np.testing.assert_array_equal(
        default[1], dj.resistance_from_motion(case, times, x, window=25)[1]
    )
    wider = dj.resistance_from_motion(case, times, x, window=27)[1]
    assert np.max(np.abs(default[1] - wider)) > 1e-6  # the window matters


@pytest.mark.slow  # a fit of its own record length: 30-40 s of compiling
def test_a_record_that_ends_at_a_section_start_does_not_cover_it():
    # The data cover a section when they reach past its start: a record that ends
    # exactly at the canopy's start (30 m) covers the lines only (a section with no
    # data would leave its F_fr and K undetermined).
    truth = dj.case_from_dict(_ground_dict())
    times, x, _ = _synthetic(truth)
    end = int(np.argmax(x >= 30.0))
    assert 0 < end and x[end - 1] < 30.0
    x = x[: end + 1].copy()
    x[end] = 30.0  # within a step of the record (1 ms) of where it was
    fit = dj.fit_resistance(truth, times[: end + 1], x)
    assert [s.index for s in fit.sections] == [0]
    assert np.isfinite(fit.sections[0].friction_std)


@pytest.mark.slow  # a fit and scipy's least squares on the simulation: about a minute
def test_fit_with_rates_is_the_optimum_of_its_documented_weights():
    # fit_resistance with rates: a first pass with unit weights, then a second with
    # the position and rate residuals weighted by 1 / (their RMS after the first).
    # Written here again with scipy's least squares on the same simulated ground
    # test: its first pass from the true values gives the weights; its second pass,
    # started at deployjax's answer, must not move from it (the answer is the
    # optimum of the documented weighted objective), while the unweighted optimum
    # lies elsewhere (the weights matter to this noisy record).
    from scipy.optimize import least_squares

    truth = dj.case_from_dict(_ground_dict())
    times, x, rate = _synthetic(truth)
    rng = np.random.default_rng(5)
    x = x + rng.normal(0, 0.02, len(x))
    rate = rate + rng.normal(0, 0.2, len(x))
    fit = dj.fit_resistance(truth, times, x, rate)
    assert fit.converged
    indices = [s.index for s in fit.sections]
    n = len(indices)

    def residuals(log_parameters, weights):
        values = np.exp(log_parameters)
        case = dj.set_parameters(
            truth,
            {
                **{
                    f"parachute.sections[{i}].friction": values[j]
                    for j, i in enumerate(indices)
                },
                **{
                    f"parachute.sections[{i}].pressure_parameter": values[n + j]
                    for j, i in enumerate(indices)
                },
            },
        )
        state = np.asarray(
            dj.simulate_ground_test(case, sample_times=times).samples.state
        )
        return np.concatenate(
            [(state[:, 0] - x) * weights[0], (state[:, 1] - rate) * weights[1]]
        )

    sections = truth.parachute.sections
    true = np.log(
        [sections[i].friction for i in indices]
        + [sections[i].pressure_parameter for i in indices]
    )
    tight = {"xtol": 1e-14, "ftol": 1e-14, "gtol": 1e-14, "x_scale": "jac"}
    first = least_squares(residuals, true, args=([1.0, 1.0],), **tight)
    unit = residuals(first.x, [1.0, 1.0])
    weights = [
        1.0 / np.sqrt(np.mean(unit[: len(x)] ** 2)),
        1.0 / np.sqrt(np.mean(unit[len(x) :] ** 2)),
    ]
    answer = np.array(
        [s.friction for s in fit.sections]
        + [s.pressure_parameter for s in fit.sections]
    )
    second = least_squares(
        residuals, np.log(answer), args=(weights,), diff_step=1e-5, **tight
    )
    # Measured: scipy moves it by 5e-9 at most (relative); the unweighted optimum is
    # 0.3-3 % away.
    np.testing.assert_allclose(np.exp(second.x), answer, rtol=1e-6)
    assert np.max(np.abs(np.exp(first.x) / answer - 1)) > 1e-3


BAD_FILES = {
    "missing column": (
        "t,rate\n" + "".join(f"{i},{i}\n" for i in range(20)),
        "missing column 'x'",
    ),
    "unknown column": (
        "t,x,y\n" + "".join(f"{i},{i},1\n" for i in range(20)),
        "unknown column 'y'",
    ),
    "not a number": (
        "t,x\n" + "".join(f"{i},{i}\n" for i in range(20)) + "21,abc\n",
        "not a number",
    ),
    "non-finite": (
        "t,x\n" + "".join(f"{i},{i}\n" for i in range(20)) + "21,nan\n",
        "not finite",
    ),
    "short": ("t,x\n0,0\n1,1\n", "at least"),
    "non-monotonic": (
        "t,x\n" + "".join(f"{i},{i}\n" for i in range(20)) + "5,3\n",
        "not increasing",
    ),
    "ragged": (
        "t,x\n" + "".join(f"{i},{i}\n" for i in range(20)) + "21\n",
        "expected 2 values",
    ),
    "empty": ("", "empty file"),
}


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_bad_measurement_files(tmp_path, name):
    text, message = BAD_FILES[name]
    path = tmp_path / "m.csv"
    path.write_text(text)
    with pytest.raises(MeasurementError, match=message):
        read_measurements(path)


def test_cli_ground_test_csv_and_fit(tmp_path):
    # The installed console script (its exit statuses are what a shell sees).
    csv = tmp_path / "test.csv"
    out = deployjax_json("ground-test", "--json", "--csv", csv)
    assert out["status"] == "full_stretch"
    data = read_measurements(csv)
    assert set(data) == {"t", "x", "rate"}
    assert np.allclose(np.diff(data["t"]), 1e-3)
    noisy = tmp_path / "noisy.csv"
    rng = np.random.default_rng(0)
    noisy.write_text(
        "t,x\n"
        + "".join(
            f"{float(t)!r},{float(x + rng.normal(0, 0.01))!r}\n"
            for t, x in zip(data["t"], data["x"], strict=True)
        )
    )
    plot = tmp_path / "fit.png"
    out = deployjax_json("fit", GROUND_CASE, noisy, "--json", "--plot", plot)
    assert set(out) == {
        "sections",
        "residual_rms",
        "rate_residual_rms",
        "points",
        "converged",
        "stalled",
        "iterations",
    }
    assert out["converged"] is True and out["stalled"] is False
    assert out["rate_residual_rms"] is None and 0 < out["iterations"] <= 100
    assert [s["name"] for s in out["sections"]] == ["suspension lines", "canopy"]
    lines = out["sections"][0]
    assert set(lines) == {"name", "friction", "pressure_parameter"}
    assert abs(lines["friction"]["value"] - 30.0) < 3 * lines["friction"]["std"]
    assert out["points"] == len(data["t"])
    assert plot.read_bytes()[:4] == b"\x89PNG"


def test_cli_fit_bad_input_exits_2(tmp_path, run_cli):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x\n1,2\n")
    status, _, stderr = run_cli("fit", GROUND_CASE, bad)
    assert status == 2 and "at least" in stderr
    assert len(stderr.strip().splitlines()) == 1
    status, _, stderr = run_cli("fit", GROUND_CASE, tmp_path / "none.csv")
    assert status == 2 and "no such measurement file" in stderr
    # A starting guess the fit (of logarithms) cannot start from.
    good = tmp_path / "good.csv"
    good.write_text(
        "t,x\n" + "".join(f"{0.01 * i},{0.04 * i * i}\n" for i in range(30))
    )
    zero = tmp_path / "zero.toml"
    zero.write_text(
        GROUND_CASE.read_text().replace("friction = 30.0", "friction = 0.0", 1)
    )
    status, _, stderr = run_cli("fit", zero, good)
    assert status == 2, stderr
    assert (
        "parachute.sections[0].friction: the fit's starting guess must be positive"
        in stderr
    )
    assert len(stderr.strip().splitlines()) == 1
    status, _, _ = run_cli(
        "ground-test", Path(dj.__file__).parent / "cases" / "default.toml", "--json"
    )
    assert status == 0  # a mortar flight case also runs as a ground test
    drogue = tmp_path / "drogue.toml"
    drogue.write_text(
        dj.default_case_text().replace('system = "mortar"', 'system = "drogue"')
    )
    status, _, stderr = run_cli("ground-test", drogue)
    assert status == 2 and "drogue" in stderr
