"""The sizing relations, eqs. (9)-(12) and (D2)-(D6): hand-checked values, gradients
against central finite differences, and eq. (10) against an independent solution of
the balances (D2)-(D5)."""

import itertools
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import central_difference, deployjax_json, run_deployjax
from scipy.optimize import fsolve

import deployjax  # noqa: F401  (enables float64)
from deployjax import STANDARD_GRAVITY as G0
from deployjax import (
    EjectionBalance,
    drogue_weight,
    flight_ejection_balance,
    flight_ejection_feasible,
    flight_ejection_velocity,
    mortar_reaction_load,
    rocket_weight,
)
from deployjax.internal import main

#: A ground-tested mortar flown at altitude, with round masses: a 10 kg pack on a
#: 100 kg vehicle (weights at g0), (Delta v)_G = 30 m/s at sea level, flown at 325 Pa.
EJECTION = {
    "ground_pack_weight": 10.0 * G0,  # N, (m_p)_G = 10 kg
    "flight_pack_weight": 10.0 * G0,  # N
    "vehicle_weight": 100.0 * G0,  # N
    "ground_velocity": 30.0,  # m/s
    "ground_pressure": 101325.0,  # Pa
    "flight_pressure": 325.0,  # Pa
    "bore_area": 0.05,  # m^2
    "stroke": 0.4,  # m
}
EJECTION_ARGS = tuple(EJECTION)


def check_gradients(f, args, rel=1e-6, abs_=1e-9):
    """jax.grad of ``f`` with respect to each of ``args`` against finite differences."""
    args = tuple(float(a) for a in args)
    grads = jax.grad(f, argnums=tuple(range(len(args))))(*args)
    for i, g in enumerate(grads):
        expected = central_difference(
            lambda x, i=i: f(*args[:i], x, *args[i + 1 :]), args[i]
        )
        assert float(g) == pytest.approx(expected, rel=rel, abs=abs_), (i, args)


# --------------------------------------------------------------------------------------
# Eq. (9): reaction load.
# --------------------------------------------------------------------------------------


def test_mortar_reaction_load_by_hand():
    # (1/0.6) * (1/2) * 30 kg * (38 m/s)^2 = 15 * 1444 / 0.6 = 21660 / 0.6 = 36100 N
    assert float(mortar_reaction_load(30.0, 38.0, 0.6)) == pytest.approx(
        36100.0, rel=1e-14
    )
    # (1/0.3) * (1/2) * 1 kg * (5 m/s)^2 = 12.5 / 0.3 = 41.666... N
    assert float(mortar_reaction_load(1.0, 5.0, 0.3)) == pytest.approx(
        41.666666666666667, rel=1e-14
    )


def test_mortar_reaction_load_gradients():
    check_gradients(mortar_reaction_load, (30.0, 38.0, 0.6))
    check_gradients(mortar_reaction_load, (2.5, 12.0, 0.25))


def test_mortar_reaction_load_broadcasts():
    loads = mortar_reaction_load(jnp.array([30.0, 60.0]), 38.0, 0.6)
    np.testing.assert_allclose(loads, [36100.0, 72200.0], rtol=1e-14)


# --------------------------------------------------------------------------------------
# Eq. (10): flight ejection velocity.
# --------------------------------------------------------------------------------------


def test_flight_ejection_velocity_by_hand():
    # braces: 30^2 + 2 (101325 - 325) Pa * 0.05 m^2 * 0.4 m / 10 kg
    #       = 900 + 2 * 2020 / 10 = 900 + 404 = 1304 m^2/s^2
    # factors: (W_G / W_F) = 1, (1 + W_F / W_v) = 1 + 10/100 = 1.1
    # (Delta v)_F = sqrt(1.1 * 1304) = sqrt(1434.4) = 37.87347356660067 m/s
    value = flight_ejection_velocity(**EJECTION)
    assert float(value) == pytest.approx(37.87347356660067, rel=1e-13)
    assert bool(flight_ejection_feasible(**EJECTION))


def test_flight_ejection_velocity_same_conditions_only_recoil():
    # Same pack, same pressure: (Delta v)_F = (Delta v)_G sqrt(1 + W_p/W_v)
    #   = 30 * sqrt(1.1) = 31.464265445104548 m/s (the vehicle recoils in flight).
    args = dict(EJECTION, flight_pressure=EJECTION["ground_pressure"])
    assert float(flight_ejection_velocity(**args)) == pytest.approx(
        31.464265445104548, rel=1e-13
    )


def test_flight_ejection_velocity_pack_weights_and_gravity():
    # Ground pack 20 kg at g = 3.71 (weights 74.2 N), flight pack 10 kg (37.1 N),
    # vehicle 40 kg (148.4 N), no pressure difference:
    # (Delta v)_F^2 = (20/10) (1 + 10/40) 30^2 = 2 * 1.25 * 900 = 2250
    # (Delta v)_F = sqrt(2250) = 47.43416490252569 m/s
    args = dict(
        EJECTION,
        ground_pack_weight=74.2,
        flight_pack_weight=37.1,
        vehicle_weight=148.4,
        flight_pressure=EJECTION["ground_pressure"],
        gravity=3.71,
    )
    assert float(flight_ejection_velocity(**args)) == pytest.approx(
        47.43416490252569, rel=1e-13
    )
    # The pressure term does depend on g, through (m_p)_G = W_G / g:
    # 2 * 1000 Pa * 0.05 * 0.4 / (74.2 / 3.71 = 20 kg) = 2 m^2/s^2
    # (Delta v)_F^2 = 2 * 1.25 * (900 + 2) = 2255 -> 47.486840282 m/s
    args["flight_pressure"] = args["ground_pressure"] - 1000.0
    assert float(flight_ejection_velocity(**args)) == pytest.approx(
        math.sqrt(2255.0), rel=1e-13
    )


def test_flight_ejection_velocity_gradients():
    f = flight_ejection_velocity
    check_gradients(f, tuple(EJECTION.values()))
    # With gravity as an argument too, and a flight pressure above the ground's.
    args = dict(EJECTION, flight_pressure=120000.0, gravity=3.71)
    check_gradients(f, tuple(args.values()))


def test_flight_ejection_infeasible_is_zero_not_nan():
    # Braces: 900 + 2 (0 - 101325) * 0.05 * 0.4 / 10 = 900 - 405.3 = 494.7 > 0 ...
    args = dict(EJECTION, ground_pressure=0.0, flight_pressure=101325.0)
    assert bool(flight_ejection_feasible(**args))
    # ... but with a 1 m stroke: 900 - 1013.25 = -113.25 < 0: no ejection.
    args["stroke"] = 1.0
    assert not bool(flight_ejection_feasible(**args))
    value = flight_ejection_velocity(**args)
    assert float(value) == 0.0
    grads = jax.grad(flight_ejection_velocity, argnums=tuple(range(8)))(
        *(float(v) for v in args.values())
    )
    assert all(np.isfinite(float(g)) and float(g) == 0.0 for g in grads)
    balance = flight_ejection_balance(**args, initial_velocity=450.0)
    assert not bool(balance.feasible)
    assert float(balance.pack_velocity) == 450.0
    assert float(balance.vehicle_velocity) == 450.0
    assert float(balance.relative_velocity) == 0.0


def test_flight_ejection_velocity_under_jit_and_vmap():
    f = jax.jit(flight_ejection_velocity)
    assert float(f(**EJECTION)) == pytest.approx(37.87347356660067, rel=1e-13)
    strokes = jnp.array([0.4, 1.0])
    values = jax.vmap(
        lambda s: flight_ejection_velocity(
            **dict(EJECTION, stroke=s, ground_pressure=0.0, flight_pressure=101325.0)
        )
    )(strokes)
    # stroke 0.4: sqrt(1.1 * 494.7) = sqrt(544.17) = 23.327451639...; stroke 1: 0
    np.testing.assert_allclose(values, [math.sqrt(544.17), 0.0], rtol=1e-13)
    feasible = jax.vmap(
        lambda s: flight_ejection_feasible(
            **dict(EJECTION, stroke=s, ground_pressure=0.0, flight_pressure=101325.0)
        )
    )(strokes)
    assert feasible.tolist() == [True, False]


# --------------------------------------------------------------------------------------
# Eqs. (D2)-(D5): the balances eq. (10) is derived from.
# --------------------------------------------------------------------------------------


def solve_balances(
    ground_pack_weight,
    flight_pack_weight,
    vehicle_weight,
    ground_velocity,
    ground_pressure,
    flight_pressure,
    bore_area,
    stroke,
    initial_velocity,
    gravity=G0,
):
    """(v_p, v_v) from (D2)-(D5) by scipy's fsolve, independently of the library."""
    m_g = ground_pack_weight / gravity
    m_p = flight_pack_weight / gravity
    m_v = vehicle_weight / gravity
    v0 = initial_velocity
    e_f = 0.5 * m_g * ground_velocity**2 + (
        (ground_pressure - flight_pressure) * bore_area * stroke
    )
    assert e_f > 0.0
    scale_e = e_f
    scale_m = (m_p + m_v) * max(abs(v0), ground_velocity)

    def residuals(x):
        v_p, v_v = x
        energy = 0.5 * m_p * (v_p**2 - v0**2) + 0.5 * m_v * (v_v**2 - v0**2)  # (D4)
        momentum = m_v * v_v + m_p * v_p - (m_v + m_p) * v0  # (D5)
        return [(energy - e_f) / scale_e, momentum / scale_m]

    # The pack leaves rearward: start from v_p below v0 (the other root throws it
    # forward).
    guess_rate = math.sqrt(2.0 * e_f / m_p)
    solution, _, _, message = fsolve(
        residuals, [v0 - guess_rate, v0], xtol=1e-13, full_output=True
    )
    # Convergence is judged by the residuals: at this xtol fsolve often reports "not
    # making good progress" once it is at the last digits.
    assert max(abs(r) for r in residuals(solution)) < 1e-10, message
    return solution


GRID = list(
    itertools.product(
        [50.0, 300.0],  # (W_p)_G, N
        [50.0, 300.0],  # (W_p)_F, N
        [500.0, 8000.0],  # W_v, N
        [10.0, 38.0],  # (Delta v)_G, m/s
        [(101325.0, 287.0), (101325.0, 101325.0), (0.0, 5000.0)],  # (p_G, p_F), Pa
        [0.02, 0.07],  # A_M, m^2
        [0.3, 0.6],  # L, m
        [-30.0, 0.0, 450.0],  # (v_v)_o, m/s
    )
)


def _grid_args(point):
    w_g, w_f, w_v, dv, (p_g, p_f), area, stroke, v0 = point
    return (
        {
            "ground_pack_weight": w_g,
            "flight_pack_weight": w_f,
            "vehicle_weight": w_v,
            "ground_velocity": dv,
            "ground_pressure": p_g,
            "flight_pressure": p_f,
            "bore_area": area,
            "stroke": stroke,
        },
        v0,
    )


def test_eq10_against_fsolve_of_the_balances_over_a_grid():
    checked = 0
    for point in GRID:
        args, v0 = _grid_args(point)
        if not bool(flight_ejection_feasible(**args)):
            continue
        v_p, v_v = solve_balances(**args, initial_velocity=v0)
        # The pack is ejected rearward: v_p < v_v, and v_v - v_p is (Delta v)_F.
        assert v_p < v_v
        expected = v_v - v_p
        assert float(flight_ejection_velocity(**args)) == pytest.approx(
            expected, rel=1e-9
        ), point
        balance = flight_ejection_balance(**args, initial_velocity=v0)
        assert isinstance(balance, EjectionBalance) and bool(balance.feasible)
        assert float(balance.pack_velocity) == pytest.approx(v_p, rel=1e-9, abs=1e-9)
        assert float(balance.vehicle_velocity) == pytest.approx(v_v, rel=1e-11)
        checked += 1
    # Some grid points are infeasible ((p_G, p_F) = (0, 5000) with a light pack and a
    # slow ground ejection), most are not.
    assert checked > 0.8 * len(GRID)


def test_balance_closed_form_equals_eq10_over_the_grid():
    for point in GRID:
        args, v0 = _grid_args(point)
        balance = flight_ejection_balance(**args, initial_velocity=v0)
        feasible = bool(flight_ejection_feasible(**args))
        assert bool(balance.feasible) == feasible
        assert float(balance.relative_velocity) == pytest.approx(
            float(flight_ejection_velocity(**args)), rel=1e-9, abs=1e-9
        ), point
        if feasible:
            # Momentum (D5) and energy (D4) hold.
            m_p = args["flight_pack_weight"] / G0
            m_v = args["vehicle_weight"] / G0
            v_p = float(balance.pack_velocity)
            v_v = float(balance.vehicle_velocity)
            assert m_v * v_v + m_p * v_p == pytest.approx((m_v + m_p) * v0, abs=1e-8)
            energy = 0.5 * m_p * (v_p**2 - v0**2) + 0.5 * m_v * (v_v**2 - v0**2)
            assert energy == pytest.approx(float(balance.energy), rel=1e-8)


def test_balance_by_hand():
    # The EJECTION case from rest: E_F = (1/2) 10 kg 30^2 + 101000 * 0.05 * 0.4
    #   = 4500 + 2020 = 6520 J. Reduced mass 10*100/110 kg: (Delta v)_F^2 =
    #   2 * 6520 * 110 / 1000 = 1434.4. Momentum from rest: 10 v_p = -100 v_v, so
    #   v_v = (Delta v)_F / 11 = 3.443043051509152 and v_p = -10 (Delta v)_F / 11
    #   = -34.43043051509152 m/s.
    balance = flight_ejection_balance(**EJECTION, initial_velocity=0.0)
    assert float(balance.energy) == pytest.approx(6520.0, rel=1e-14)
    assert float(balance.vehicle_velocity) == pytest.approx(3.443043051509152, 1e-12)
    assert float(balance.pack_velocity) == pytest.approx(-34.43043051509152, 1e-12)
    # From 450 m/s everything shifts by 450 m/s.
    moving = flight_ejection_balance(**EJECTION, initial_velocity=450.0)
    assert float(moving.vehicle_velocity) == pytest.approx(453.443043051509152, 1e-12)
    assert float(moving.pack_velocity) == pytest.approx(415.56956948490848, 1e-12)


@pytest.mark.parametrize("output", ["pack_velocity", "vehicle_velocity", "energy"])
def test_balance_gradients(output):
    def f(*args):
        return getattr(flight_ejection_balance(*args), output)

    check_gradients(f, (*EJECTION.values(), 450.0))
    check_gradients(f, (*EJECTION.values(), 0.0))


# --------------------------------------------------------------------------------------
# Eqs. (11) and (12): drogue and rocket weights.
# --------------------------------------------------------------------------------------


def test_drogue_weight_by_hand():
    # 0.12 * 2 + 0.28e-3 * 405 * 2^1.5 = 0.24 + 0.1134 * 2.8284271247 = 0.24 +
    # 0.3207436359 = 0.5607436359 N
    assert float(drogue_weight(2.0, 405.0)) == pytest.approx(0.5607436359462179, 1e-13)
    # (C_D A) = 4 m^2, q = 1000 Pa: 0.48 + 0.28 * 8 = 0.48 + 2.24 = 2.72 N
    assert float(drogue_weight(4.0, 1000.0)) == pytest.approx(2.72, rel=1e-14)


def test_drogue_weight_gradients():
    check_gradients(drogue_weight, (2.0, 405.0))
    check_gradients(drogue_weight, (0.5, 12000.0))
    # d/d(C_D A) = 0.12 + 1.5 * 0.28e-3 q sqrt(C_D A) = 0.12 + 0.42e-3 * 1000 * 2
    #            = 0.96 at (4, 1000); d/dq = 0.28e-3 * 8 = 2.24e-3
    da, dq = jax.grad(drogue_weight, argnums=(0, 1))(4.0, 1000.0)
    assert float(da) == pytest.approx(0.96, rel=1e-13)
    assert float(dq) == pytest.approx(2.24e-3, rel=1e-13)


def test_rocket_weight_by_hand():
    # 1500 N s / (0.5 * 200 s) = 15 N
    assert float(rocket_weight(1500.0, 200.0, 0.5)) == pytest.approx(15.0, rel=1e-15)
    # 4000 / (0.8 * 250) = 4000 / 200 = 20 N
    assert float(rocket_weight(4000.0, 250.0, 0.8)) == pytest.approx(20.0, rel=1e-15)


def test_rocket_weight_gradients():
    check_gradients(rocket_weight, (1500.0, 200.0, 0.5))
    check_gradients(rocket_weight, (4000.0, 250.0, 0.8))


def test_rocket_weight_matches_the_rocket_module():
    rocket = deployjax.default_case().rocket
    weight = rocket_weight(
        rocket.total_impulse, rocket.specific_impulse, rocket.mass_fraction
    )
    assert float(weight) == pytest.approx(float(rocket.initial_mass) * G0, rel=1e-14)


# --------------------------------------------------------------------------------------
# The flight-velocity command.
# --------------------------------------------------------------------------------------


def _cli_args(**overrides):
    values = dict(EJECTION, **overrides)
    out = ["flight-velocity"]
    for key, value in values.items():
        out += ["--" + key.replace("_", "-"), str(value)]
    return out


def test_cli_flight_velocity_json():
    out = deployjax_json(*_cli_args(), "--json")
    assert set(out) == {"flight_ejection_velocity"}
    # sqrt(1434.4) m/s, as in test_flight_ejection_velocity_by_hand
    assert out["flight_ejection_velocity"] == pytest.approx(37.87347356660067, 1e-12)


def test_cli_flight_velocity_text(capsys):
    assert main(_cli_args()) == 0
    text = capsys.readouterr().out
    assert "flight ejection velocity: 37.8735 m/s" in text


def test_cli_flight_velocity_help():
    done = run_deployjax("flight-velocity", "--help")
    assert done.returncode == 0
    assert "usage: deployjax flight-velocity" in done.stdout
    for option, unit in [
        ("--ground-pack-weight", "(N;"),
        ("--flight-pack-weight", "(N;"),
        ("--vehicle-weight", "(N;"),
        ("--ground-velocity", "(m/s;"),
        ("--ground-pressure", "(Pa;"),
        ("--flight-pressure", "(Pa;"),
        ("--bore-area", "(m^2;"),
        ("--stroke", "(m;"),
        ("--json", "JSON"),
    ]:
        assert option in done.stdout and unit in done.stdout, option
    assert "Exit status" in done.stdout
    top = run_deployjax("--help")
    assert "flight-velocity" in top.stdout


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"stroke": "-0.4"}, "--stroke: must be > 0, got '-0.4'"),
        ({"bore_area": "0"}, "--bore-area: must be > 0, got '0'"),
        ({"ground_pack_weight": "heavy"}, "--ground-pack-weight: expected a number"),
        ({"vehicle_weight": "inf"}, "--vehicle-weight: must be finite"),
        ({"ground_velocity": "nan"}, "--ground-velocity: must be finite"),
        ({"flight_pressure": "-1"}, "--flight-pressure: must be >= 0, got '-1'"),
    ],
)
def test_cli_flight_velocity_bad_value(override, message):
    done = run_deployjax(*_cli_args(**override))
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert lines[0].startswith(f"deployjax flight-velocity: error: {message}")
    assert done.stdout == ""


def test_cli_flight_velocity_zero_pressures_allowed(capsys):
    # A vacuum ground test and flight: sqrt(1.1) * 30 m/s = 31.464265445104548
    assert main(_cli_args(ground_pressure=0.0, flight_pressure=0.0) + ["--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["flight_ejection_velocity"] == pytest.approx(31.464265445104548, 1e-12)


def test_cli_flight_velocity_missing_option():
    args = _cli_args()
    i = args.index("--stroke")
    done = run_deployjax(*(args[:i] + args[i + 2 :]))
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert "--stroke" in done.stderr


def test_cli_flight_velocity_infeasible():
    # braces: 900 - 2 * 101325 * 0.05 * 1 / 10 = 900 - 1013.25 < 0
    done = run_deployjax(
        *_cli_args(ground_pressure=0.0, flight_pressure=101325.0, stroke=1.0),
        "--json",
    )
    assert done.returncode == 1
    assert done.stdout == ""
    assert "Traceback" not in done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "infeasible" in lines[0]


# --------------------------------------------------------------------------------
# Eq. (10) at the edge of feasibility: the braces (and (E)_F of eq. D2) exactly zero,
# just above and just below it. Equal ground and flight pressures make the braces
# (Delta v)_G^2 exactly; a small excess of flight pressure makes them negative.
# --------------------------------------------------------------------------------

#: A 1 kg ground pack (9.80665 N), a 2 kg flight pack, a 1000 kg vehicle, a
#: 0.01 m^2 bore and a 0.5 m stroke: the braces are v_G^2 + 2 (p_G - p_F) 0.005 / 1.
_EDGE = {
    "ground_pack_weight": G0,
    "flight_pack_weight": 2.0 * G0,
    "vehicle_weight": 1000.0 * G0,
    "bore_area": 0.01,
    "stroke": 0.5,
}


def _edge(ground_velocity: float, pressure_excess: float) -> dict:
    """Eq. (10)'s arguments with the braces v_G^2 - 0.01 * pressure_excess."""
    return _EDGE | {
        "ground_velocity": ground_velocity,
        "ground_pressure": 1000.0,
        "flight_pressure": 1000.0 + pressure_excess,
    }


@pytest.mark.parametrize(
    "ground_velocity, pressure_excess, braces",
    [(0.0, 0.0, 0.0), (math.sqrt(0.5), 0.0, 0.5), (0.0, 50.0, -0.5)],
    ids=["zero", "just above", "just below"],
)
def test_flight_ejection_at_the_edge_of_feasibility(
    ground_velocity, pressure_excess, braces
):
    # By hand: (Delta v)_F = sqrt((W_G / W_F) (1 + W_F / W_v) braces) where the
    # braces are > 0, else no ejection (0, a zero gradient, feasible false); (E)_F =
    # (m_p)_G braces / 2 (D2), here braces / 2 J.
    args = _edge(ground_velocity, pressure_excess)
    feasible = braces > 0.0
    expected = math.sqrt(0.5 * (1.0 + 2.0 / 1000.0) * braces) if feasible else 0.0
    assert bool(flight_ejection_feasible(**args)) is feasible
    velocity = float(flight_ejection_velocity(**args))
    assert velocity == pytest.approx(expected, rel=1e-14, abs=0.0)
    balance = flight_ejection_balance(**args, initial_velocity=100.0)
    assert bool(balance.feasible) is feasible
    assert float(balance.energy) == pytest.approx(braces / 2.0, rel=1e-12, abs=1e-15)
    assert float(balance.relative_velocity) == pytest.approx(
        expected, rel=1e-12, abs=0.0
    )
    if not feasible:
        assert float(balance.pack_velocity) == float(balance.vehicle_velocity) == 100.0
    # The gradients exist everywhere, and are zero where there is no ejection
    # (at the edge itself too, where sqrt's derivative is infinite).
    for name in ("ground_velocity", "flight_pressure"):

        def velocity_of(value, name=name):
            return flight_ejection_velocity(**(args | {name: value}))

        gradient = float(jax.grad(velocity_of)(float(args[name])))
        assert np.isfinite(gradient), name
        if not feasible:
            assert gradient == 0.0, name
