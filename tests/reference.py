"""Independent high-accuracy reference of the deployment model of NASA TN D-5619.

Plain numpy + scipy; it deliberately does not import ``deployjax``, so it can be
used to check that package. The model (Huckins 1969, eqs. 1, 2, 4, 8, A5), in SI
units, with state ``y = (x, xdot, v, h)``:

* ``x`` deployed length (m), ``xdot`` deployment rate (m/s), ``v`` vehicle speed
  (m/s), ``h`` altitude (m).
* In section k (``X_k <= x < X_{k+1}``): ``m' = M_k / L_k``,
  ``m_u = sum_{j<k} M_j + m' (x - X_k)``, ``m_f = M_total - m_u``.
* ``m_e = m_f + m_b + m_{d or r}`` (A5), ``M = m_v + m_u``.
* ``F_re = F_fr + p_inf A_b K xdot / (1 + K xdot)`` (8).
* ``xddot = [F_T + (xi (CDA)_{d/r} + eta (CDA)_b) q] / m_e
  - [(CDA)_v q / M + m' xdot^2 / M + (1/M + 1/m_e) F_re]`` (1).
* ``vdot = -[(CDA)_v q / M + m' xdot^2 / M + F_re / M + g sin(gamma)]`` (2).
* ``hdot = v sin(gamma)``.
* ``T_V = m' xdot^2 + F_re + m_u (vdot + g sin(gamma))`` (4).

The run is integrated piecewise with ``solve_ivp(method="DOP853")``: a new
segment starts at every section boundary (terminal event ``x = X_{k+1}``) and at
rocket burnout (the integration goes to ``t_b`` exactly, then continues with zero
thrust). A terminal event ``xdot = 0`` (falling) ends the run with a stall.

Known limitation: events are found by the sign of their function at step ends, so a
step in which ``x`` passes a section's end, ``xdot`` then falls through zero and ``x``
is back below the end at the step's end is taken for a stall beyond that end (seen
on 1 sample in 10^5 of the dispersed case, x = 42.000123 m with 42 m in all;
``benchmarks/peer_numba.py`` searches for the end up to the stall and
``tests/test_peer_numba.py::test_full_stretch_just_before_a_stall`` and
``tests/test_simulate.py::test_full_stretch_reached_just_before_the_rate_falls_to_zero``
cover it).

Public API:

* :func:`reference_simulate` -- run one case, returning a result dict.
* :func:`tension_at_vehicle` -- ``T_V`` of eq. (4) at given states.
* :func:`derivatives` -- the right-hand side ``(xdot, xddot, vdot, hdot)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from helpers import set_path  # a case-file dict edited by parameter path
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

#: Standard gravity, used for the rocket's specific impulse whatever the planet.
G0 = 9.80665

#: Number of points of the grid on which T_V is scanned in each segment.
TENSION_GRID = 801

SYSTEMS = ("mortar", "drogue", "rocket")


@dataclass(frozen=True)
class _Model:
    system: str
    # vehicle / flight
    m_v: float
    cda_v: float
    gravity: float
    sin_gamma: float
    v0: float
    h0: float
    # parachute
    boundaries: np.ndarray  # X_0 = 0, X_1, ..., X_n (m)
    masses: np.ndarray  # M_k (kg)
    mprime: np.ndarray  # M_k / L_k (kg/m)
    friction: np.ndarray  # F_fr,k (N)
    kpar: np.ndarray  # K_k (s/m)
    mass_before: np.ndarray  # sum_{j<k} M_j (kg)
    total_mass: float
    # bag
    m_b: float
    cda_b: float
    area_b: float
    eta: float
    # extraction system
    xi: float
    cda_ext: float
    m_ext0: float
    thrust: float
    burn_time: float  # 0 when there is no burn
    mdot: float  # rocket mass flow while burning (kg/s)
    rate0: float
    # atmosphere
    density: Callable
    pressure: Callable
    # run
    time_limit: float

    @property
    def n_sections(self) -> int:
        return len(self.masses)

    @property
    def total_length(self) -> float:
        return float(self.boundaries[-1])

    def extractor_mass(self, t):
        """m_d or m_r at time t (0 for the mortar)."""
        if self.system != "rocket":
            return self.m_ext0
        return self.m_ext0 - self.mdot * np.minimum(t, self.burn_time)


def _constant(value: float) -> Callable:
    def f(h):
        h = np.asarray(h, dtype=float)
        return np.full(h.shape, value) if h.ndim else value

    return f


def _build(case: dict, system: str | None, density, pressure) -> _Model:
    system = system if system is not None else case["deployment"]["system"]
    if system not in SYSTEMS:
        raise ValueError(f"unknown system {system!r}")
    if system not in case:
        raise ValueError(f"case has no [{system}] table")

    atm = case.get("atmosphere", {})
    model = atm.get("model", "constant")
    if density is None:
        if model != "constant":
            raise ValueError(f"atmosphere model {model!r}: pass density=")
        density = _constant(float(atm["density"]))
    if pressure is None:
        if model != "constant":
            raise ValueError(f"atmosphere model {model!r}: pass pressure=")
        pressure = _constant(float(atm["pressure"]))

    flight = case["flight"]
    gamma = math.radians(float(flight.get("flight_path_angle", 0.0)))
    sections = case["parachute"]["sections"]
    lengths = np.array([float(s["length"]) for s in sections])
    masses = np.array([float(s["mass"]) for s in sections])
    if np.any(lengths <= 0):
        raise ValueError("section lengths must be positive")
    bag = case["bag"]
    tab = case[system]

    xi = cda_ext = m_ext0 = thrust = burn_time = mdot = 0.0
    if system == "mortar":
        rate0 = float(tab["ejection_velocity"])
    elif system == "drogue":
        rate0 = float(tab["initial_rate"])
        xi = float(tab["wake_factor"])
        cda_ext = float(tab["drag_area"])
        m_ext0 = float(tab["mass"])
    else:
        rate0 = float(tab["initial_rate"])
        xi = float(tab["wake_factor"])
        cda_ext = float(tab["drag_area"])
        impulse = float(tab["total_impulse"])
        thrust = float(tab["thrust"])
        isp = float(tab["specific_impulse"])
        zeta = float(tab["mass_fraction"])
        m_ext0 = impulse / (zeta * isp * G0)
        if thrust > 0.0:
            burn_time = impulse / thrust
            mdot = thrust / (isp * G0)

    return _Model(
        system=system,
        m_v=float(case["vehicle"]["mass"]),
        cda_v=float(case["vehicle"]["drag_area"]),
        gravity=float(case.get("planet", {}).get("gravity", 9.80665)),
        sin_gamma=math.sin(gamma),
        v0=float(flight["velocity"]),
        h0=float(flight["altitude"]),
        boundaries=np.concatenate([[0.0], np.cumsum(lengths)]),
        masses=masses,
        mprime=masses / lengths,
        friction=np.array([float(s["friction"]) for s in sections]),
        kpar=np.array([float(s["pressure_parameter"]) for s in sections]),
        mass_before=np.concatenate([[0.0], np.cumsum(masses)[:-1]]),
        total_mass=float(masses.sum()),
        m_b=float(bag["mass"]),
        cda_b=float(bag["drag_area"]),
        area_b=float(bag["area"]),
        eta=float(bag["wake_factor"]),
        xi=xi,
        cda_ext=cda_ext,
        m_ext0=m_ext0,
        thrust=thrust,
        burn_time=burn_time,
        mdot=mdot,
        rate0=rate0,
        density=density,
        pressure=pressure,
        time_limit=float(case.get("simulation", {}).get("time_limit", 20.0)),
    )


def _terms(m: _Model, k: int, t, y):
    """Common terms at state(s) y in section k: (m', m_u, M, m_e, q, F_re)."""
    x, xdot, v, h = y
    mp = m.mprime[k]
    m_u = m.mass_before[k] + mp * (x - m.boundaries[k])
    big_m = m.m_v + m_u
    m_e = (m.total_mass - m_u) + m.m_b + m.extractor_mass(t)
    q = 0.5 * m.density(h) * v * v
    kx = m.kpar[k] * xdot
    f_re = m.friction[k] + m.pressure(h) * m.area_b * kx / (1.0 + kx)
    return mp, m_u, big_m, m_e, q, f_re


def _rhs(m: _Model, k: int, burning: bool, t, y):
    x, xdot, v, h = y
    mp, m_u, big_m, m_e, q, f_re = _terms(m, k, t, y)
    thrust = m.thrust if burning else 0.0
    pull = thrust + (m.xi * m.cda_ext + m.eta * m.cda_b) * q
    xddot = pull / m_e - (
        m.cda_v * q / big_m
        + mp * xdot * xdot / big_m
        + (1.0 / big_m + 1.0 / m_e) * f_re
    )
    vdot = -(
        m.cda_v * q / big_m
        + mp * xdot * xdot / big_m
        + f_re / big_m
        + m.gravity * m.sin_gamma
    )
    hdot = v * m.sin_gamma
    return np.array([xdot, xddot, vdot, hdot])


def _tension(m: _Model, k: int, t, y):
    """T_V of eq. (4), with vdot from eq. (2); y may be (4,) or (4, n)."""
    y = np.asarray(y, dtype=float)
    x, xdot, v, h = y
    mp, m_u, big_m, m_e, q, f_re = _terms(m, k, t, y)
    vdot = -(
        m.cda_v * q / big_m
        + mp * xdot * xdot / big_m
        + f_re / big_m
        + m.gravity * m.sin_gamma
    )
    return mp * xdot * xdot + f_re + m_u * (vdot + m.gravity * m.sin_gamma)


def derivatives(
    case: dict,
    system: str | None,
    t,
    y,
    section_index: int,
    burning: bool,
    *,
    density=None,
    pressure=None,
) -> np.ndarray:
    """``(xdot, xddot, vdot, hdot)`` of the model at a state ``y = (x, xdot, v, h)``."""
    m = _build(case, system, density, pressure)
    return _rhs(m, section_index, bool(burning), t, np.asarray(y, dtype=float))


def tension_at_vehicle(
    case: dict,
    system: str | None,
    t,
    y,
    section_index: int,
    burning: bool,
    *,
    density=None,
    pressure=None,
):
    """Line tension at the vehicle T_V (N), eq. (4), at state(s) ``y``.

    ``y`` is ``(x, xdot, v, h)``, shape (4,) or (4, n) with ``t`` of shape (n,).
    ``section_index`` is the section being unfurled (it fixes m', F_fr and K: T_V
    jumps at a section boundary). ``burning`` does not enter T_V (the thrust acts
    on the bag only) and is accepted for symmetry with the integrator's segments.
    """
    del burning
    m = _build(case, system, density, pressure)
    return _tension(m, section_index, t, y)


def _min_over_segment(m: _Model, seg: dict):
    """(min T_V, time) over one segment, from a grid scan refined by Brent's method."""
    ta, tb, k, sol = seg["t_start"], seg["t_end"], seg["section_index"], seg["sol"]
    if not tb > ta:
        tension = float(_tension(m, k, ta, seg["y_start"]))
        return tension, ta
    tg = np.linspace(ta, tb, TENSION_GRID)
    tg[0], tg[-1] = ta, tb
    yg = sol(tg)
    yg[:, 0] = seg["y_start"]
    yg[:, -1] = seg["y_end"]
    tens = _tension(m, k, tg, yg)
    i = int(np.argmin(tens))
    best = (float(tens[i]), float(tg[i]))
    lo, hi = tg[max(i - 1, 0)], tg[min(i + 1, len(tg) - 1)]

    def f(s):
        return float(_tension(m, k, s, sol(s)))

    res = minimize_scalar(
        f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-14 * max(1.0, tb)}
    )
    if res.fun < best[0]:
        best = (float(res.fun), float(res.x))
    return best


def reference_simulate(
    case: dict,
    system: str | None = None,
    rtol: float = 1e-11,
    atol: float = 1e-12,
    density=None,
    pressure=None,
    *,
    method: str = "DOP853",
) -> dict:
    """Integrate one deployment to full stretch, stall or the time limit.

    Args:
        case: a case-file dict (as from ``tomllib.loads``).
        system: ``"mortar"``, ``"drogue"`` or ``"rocket"``; default
            ``case["deployment"]["system"]``.
        rtol, atol: tolerances of ``solve_ivp``.
        density, pressure: numpy callables of altitude (kg/m^3, Pa) overriding
            the case's atmosphere; required unless ``atmosphere.model`` is
            ``"constant"``.
        method: ``solve_ivp`` method (DOP853 unless cross-checking).

    Returns:
        dict with ``status`` (``"full_stretch"``, ``"stall"`` or
        ``"time_limit"``), ``deployment_time`` (s, time the run ended),
        ``deployed_length`` (m), ``rate_at_end`` (m/s), ``vehicle_velocity_at_end``
        (m/s), ``altitude_at_end`` (m), ``min_tension`` (N, minimum of T_V over the
        run, both sides of each section jump included), ``min_tension_time`` (s),
        ``segments`` (list of ``(t_start, t_end, section_index, burning)``),
        ``solutions`` (per segment: dict with the dense ``sol`` and the fields of
        ``segments``, plus ``y_start`` and ``y_end``) and ``burn_time`` (s, rocket
        only, else None).
    """
    m = _build(case, system, density, pressure)
    n = m.n_sections
    t = 0.0
    y = np.array([0.0, m.rate0, m.v0, m.h0])
    k = 0
    burning = m.system == "rocket" and m.burn_time > 0.0
    solutions: list[dict] = []
    status = None

    # Stall at t = 0: the pack is not moving and not accelerating outwards.
    if y[1] <= 0.0 and _rhs(m, k, burning, t, y)[1] <= 0.0:
        status = "stall"
        solutions.append(
            dict(
                t_start=t,
                t_end=t,
                section_index=k,
                burning=burning,
                sol=None,
                y_start=y.copy(),
                y_end=y.copy(),
            )
        )

    while status is None:
        t_stop = min(m.burn_time, m.time_limit) if burning else m.time_limit
        edge = float(m.boundaries[k + 1])

        def boundary(t_, y_, edge=edge):
            return y_[0] - edge

        boundary.terminal = True
        boundary.direction = 1.0

        def stall(t_, y_):
            return y_[1]

        stall.terminal = True
        stall.direction = -1.0

        sol = solve_ivp(
            lambda t_, y_, k=k, b=burning: _rhs(m, k, b, t_, y_),
            (t, t_stop),
            y,
            method=method,
            rtol=rtol,
            atol=atol,
            events=(boundary, stall),
            dense_output=True,
        )
        if sol.status < 0:
            raise RuntimeError(f"solve_ivp failed: {sol.message}")

        hit = None  # (time, state, kind)
        for kind, te, ye in (
            ("boundary", sol.t_events[0], sol.y_events[0]),
            ("stall", sol.t_events[1], sol.y_events[1]),
        ):
            if len(te) and (hit is None or te[0] < hit[0]):
                hit = (float(te[0]), np.array(ye[0], dtype=float), kind)

        if sol.status == 1 and hit is not None:
            t_end, y_end, kind = hit
            if kind == "boundary":
                y_end[0] = edge
        else:
            t_end, y_end, kind = float(sol.t[-1]), sol.y[:, -1].copy(), "end"

        solutions.append(
            dict(
                t_start=t,
                t_end=t_end,
                section_index=k,
                burning=burning,
                sol=sol.sol,
                y_start=y.copy(),
                y_end=y_end.copy(),
            )
        )
        t, y = t_end, y_end
        if kind == "boundary":
            if k == n - 1:
                status = "full_stretch"
            else:
                k += 1
        elif kind == "stall":
            status = "stall"
        elif burning and t_stop == m.burn_time and m.burn_time < m.time_limit:
            burning = False
        else:
            status = "time_limit"

    best = (math.inf, 0.0)
    for seg in solutions:
        cand = _min_over_segment(m, seg)
        if cand[0] < best[0]:
            best = cand

    return {
        "status": status,
        "deployment_time": float(t),
        "deployed_length": float(y[0]),
        "rate_at_end": float(y[1]),
        "vehicle_velocity_at_end": float(y[2]),
        "altitude_at_end": float(y[3]),
        "min_tension": float(best[0]),
        "min_tension_time": float(best[1]),
        "segments": [
            (s["t_start"], s["t_end"], s["section_index"], s["burning"])
            for s in solutions
        ],
        "solutions": solutions,
        "burn_time": m.burn_time if m.system == "rocket" else None,
    }


def reference_monte_carlo(case: dict, samples: dict, system: str | None = None):
    """Each drawn sample (``samples``: path -> values) through
    :func:`reference_simulate`, and its failures by the rule docs/uncertainty.md states
    (written here again, not taken from deployjax): ``slack`` when the minimum T_V
    is below ``constraints.min_tension``, ``stall`` when the run stopped short of
    full stretch (whatever stopped it: a stall, the time limit), ``late`` when it
    ended (at full stretch or short of it) after ``max_deployment_time``, ``any``
    of those.

    Returns a dict of numpy arrays: ``status`` (strings), ``min_tension``,
    ``deployment_time``, and one boolean array per failure mode."""
    import copy

    paths = list(samples)
    count = len(samples[paths[0]])
    limits = case.get("constraints", {})
    required = limits.get("min_tension", 0.0)
    latest = limits.get("max_deployment_time", 2.0)
    status, tension, time = [], [], []
    for i in range(count):
        sample = copy.deepcopy(case)
        for path in paths:
            set_path(sample, path, float(samples[path][i]))
        run = reference_simulate(sample, system)
        status.append(run["status"])
        tension.append(run["min_tension"])
        time.append(run["deployment_time"])
    status = np.array(status)
    tension, time = np.array(tension), np.array(time)
    slack = tension < required
    stall = status != "full_stretch"
    late = time > latest
    return {
        "status": status,
        "min_tension": tension,
        "deployment_time": time,
        "slack": slack,
        "stall": stall,
        "late": late,
        "any": slack | stall | late,
    }
