"""The Numba peer: the deployment model of TN D-5619 as a plain compiled loop.

The model of ``tests/reference.py`` (Huckins 1969, eqs. 1, 2, 4, 8, A5; state
``(x, xdot, v, h)``; section k with ``m' = M_k / L_k``; a mortar, a drogue or a
rocket, whose burnout ends its thrust), written the way a designer would write it
without deployjax: ``@numba.njit(cache=True)`` functions over float64 scalars and
small arrays, one sample after another (``simulate_batch``) or over threads
(``simulate_batch_parallel``, ``numba.prange`` in chunks of 1024 samples).
Nothing of deployjax is imported; it is the peer of ``deployjax montecarlo`` in
``benchmarks/montecarlo_peer.py`` and is checked against the scipy reference by
``tests/test_peer_numba.py``.

Numerics (the integrator a careful hand-written peer uses, with deployjax's
step-size rule so that the two take comparable steps):

* Dormand-Prince 5(4) (FSAL), the error scaled by ``atol + rtol max(|y0|, |y1|)``
  in the RMS norm, a step kept when that error is below 1 (rtol and atol from the
  case's ``[simulation]``, default 1e-8 each, deployjax's defaults).
* The step-size rule of diffrax's ``PIDController`` with its defaults, as deployjax
  uses it: an I controller, the next step ``0.9 err^(-1/6)`` times the last
  (clipped to [1, 10] after a kept step, [0.2, 0.9] after a rejected one), and
  diffrax's initial step (Hairer's rule, two evaluations) at every segment's
  start: t = 0, each section end, burnout.
* Burnout and the time limit: the step is clipped to end on them exactly (as the
  reference integrates to the burnout time), and the integration restarts there.
* A section's end (full stretch at the last) and a stall (``xdot`` falling to 0)
  are located on the kept step's dense output (the DP5 free interpolant, order 4)
  by a safeguarded Newton search, to 1e-10 m in ``x`` and 1e-10 m/s in ``xdot``;
  the step ends there and the next segment starts from that state (``x`` set to
  the section's end exactly, as the reference does). In a step where ``xdot``
  falls through 0, the section's end is looked for up to the stall (``x`` rises
  until then and falls after, so it may pass the end and be back below it at the
  step's end: a crossing the reference's sign test at step ends misses, reporting
  a stall at ``x`` beyond the total length). Two crossings of ``xdot = 0`` inside
  one step are not seen (nor by the reference).
* The minimum line tension ``T_V`` (eq. 4) is taken at every kept step's end, at
  each segment's start and end (both sides of each section's jump) and at the
  interior minima of a step: where ``dT_V/dt`` goes from negative to positive
  across a step (both ends' rates are exact, from the FSAL stages), its zero is
  found on the dense output by the Illinois method (to 1e-10 of the step). A
  step whose ``T_V`` has a minimum and a maximum inside, with ``dT_V/dt`` of the
  same sign at both ends, is not searched.
* A segment that needs more than ``simulation.max_steps`` steps (kept and
  rejected, default 1024, as deployjax) ends with status ``solver_failure``.

Covered: the three systems, rocket burnout (and a zero thrust), any flight path
angle and gravity, any number of sections, a constant atmosphere. Not covered (a
``ValueError``): ``atmosphere.model`` other than ``"constant"`` (the built-in
default and dispersed cases are constant). Not modelled, as in the reference: the
elastic lines, snatch and opening loads (``[snatch]``, ``[inflation]``,
``bag.attached``, ``bag.canopy_release_load`` are ignored): a run ends at full
stretch, a stall or the time limit, and the mortar's reaction load is not
computed (``mortar.stroke`` and ``mortar.bore_area`` are read by nothing).

Results per sample: ``status`` (0 full_stretch, 1 stall, 2 time_limit,
3 solver_failure: deployjax's codes), ``deployment_time`` (s, the run's end),
``min_tension`` (N) and ``min_tension_time`` (s), ``deployed_length`` (m),
``rate_at_end`` (m/s, the rate at full stretch where it got there),
``velocity_at_end`` (m/s), ``altitude_at_end`` (m), and the ``accepted`` and
``rejected`` steps. Failures (:func:`failures`) by the rule of
``reference_monte_carlo``: slack (min T_V below ``constraints.min_tension``),
stall (any status but full stretch), late (ended after
``constraints.max_deployment_time``), any.

Run ``python benchmarks/peer_numba.py [CASE] [--samples FILE.csv | -n N --seed S]
[--threads T] [--results FILE.npz]``: simulates the samples (default the built-in
dispersed case, its dispersions drawn with numpy; ``--samples``: the dispersed
values of a ``deployjax montecarlo --samples`` CSV, the same samples deployjax
ran) and prints a JSON line: the rate (samples per second of simulation, numba's
compilation or cache load excluded), the time of that load, the counts and the
mean steps. Needs ``pip install numba`` (the ``benchmarks`` extra).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

try:
    import numba
    from numba import njit, prange
except ImportError:  # the module still imports (its layout, its draws)
    numba = None

    def njit(*args, **kwargs):
        if args and callable(args[0]):
            return args[0]
        return lambda function: function

    prange = range

HERE = Path(__file__).resolve().parent
CASES = HERE.parent / "deployjax" / "cases"
DISPERSED_CASE = CASES / "dispersed.toml"

#: Standard gravity, for the rocket's specific impulse whatever the planet.
G0 = 9.80665

SYSTEMS = ("mortar", "drogue", "rocket")
#: Status codes (deployjax's: its ``STATUS_NAMES`` start with these four).
STATUS_NAMES = ("full_stretch", "stall", "time_limit", "solver_failure")
FULL_STRETCH, STALL, TIME_LIMIT, SOLVER_FAILURE = 0, 1, 2, 3

#: Event tolerances on the dense output: x (m) at a section's end, xdot (m/s) at a
#: stall.
LENGTH_TOLERANCE = 1e-10
RATE_TOLERANCE = 1e-10

# --------------------------------------------------------------------------------------
# The per-sample parameter vector: the case's own values (derived ones are computed
# inside the compiled code, so any dispersed path is one column).
# --------------------------------------------------------------------------------------

#: (column name, case path, default) of the head of the vector; ``system`` and
#: ``n_sections`` are filled from the case, the rest read by path.
HEAD = (
    ("system", None, None),
    ("n_sections", None, None),
    ("vehicle.mass", "vehicle.mass", None),
    ("vehicle.drag_area", "vehicle.drag_area", None),
    ("planet.gravity", "planet.gravity", 9.80665),
    ("flight.flight_path_angle", "flight.flight_path_angle", 0.0),
    ("flight.velocity", "flight.velocity", None),
    ("flight.altitude", "flight.altitude", None),
    ("bag.mass", "bag.mass", None),
    ("bag.drag_area", "bag.drag_area", None),
    ("bag.area", "bag.area", None),
    ("bag.wake_factor", "bag.wake_factor", None),
    ("atmosphere.density", "atmosphere.density", None),
    ("atmosphere.pressure", "atmosphere.pressure", None),
    ("simulation.time_limit", "simulation.time_limit", 20.0),
    ("simulation.rtol", "simulation.rtol", 1e-8),
    ("simulation.atol", "simulation.atol", 1e-8),
    ("simulation.max_steps", "simulation.max_steps", 1024),
    ("mortar.ejection_velocity", "mortar.ejection_velocity", 0.0),
    ("drogue.drag_area", "drogue.drag_area", 0.0),
    ("drogue.wake_factor", "drogue.wake_factor", 0.0),
    ("drogue.mass", "drogue.mass", 0.0),
    ("drogue.initial_rate", "drogue.initial_rate", 0.0),
    ("rocket.total_impulse", "rocket.total_impulse", 0.0),
    ("rocket.thrust", "rocket.thrust", 0.0),
    ("rocket.specific_impulse", "rocket.specific_impulse", 1.0),
    ("rocket.mass_fraction", "rocket.mass_fraction", 1.0),
    ("rocket.drag_area", "rocket.drag_area", 0.0),
    ("rocket.wake_factor", "rocket.wake_factor", 0.0),
    ("rocket.initial_rate", "rocket.initial_rate", 0.0),
)
COLUMNS = {name: i for i, (name, _, _) in enumerate(HEAD)}
SECTION_KEYS = ("length", "mass", "friction", "pressure_parameter")

# Column indices, constants of the compiled code.
P_SYSTEM, P_N = 0, 1
P_MV, P_CDAV, P_G, P_GAMMA, P_V0, P_H0 = 2, 3, 4, 5, 6, 7
P_MB, P_CDAB, P_AB, P_ETA, P_RHO, P_PRESSURE = 8, 9, 10, 11, 12, 13
P_TLIM, P_RTOL, P_ATOL, P_MAXSTEPS = 14, 15, 16, 17
P_MORTAR_RATE = 18
P_DROGUE_CDA, P_DROGUE_XI, P_DROGUE_MASS, P_DROGUE_RATE = 19, 20, 21, 22
P_IMPULSE, P_THRUST, P_ISP, P_ZETA = 23, 24, 25, 26
P_ROCKET_CDA, P_ROCKET_XI, P_ROCKET_RATE = 27, 28, 29
P_SECTIONS = len(HEAD)
assert COLUMNS["rocket.initial_rate"] == P_ROCKET_RATE

#: Paths the model reads nowhere (the mortar's reaction load only): a dispersion
#: of one is accepted and changes nothing.
UNREAD = frozenset({"mortar.stroke", "mortar.bore_area"})

# Derived values (per sample, in the compiled code).
D_MV, D_CDAV, D_GSIN, D_SING, D_RHO, D_PRESSURE, D_AB = 0, 1, 2, 3, 4, 5, 6
D_PULL, D_MEXT0, D_MDOT, D_TB, D_THRUST, D_MTOT, D_MB = 7, 8, 9, 10, 11, 12, 13
D_SIZE = 14
# Rows of the per-section table.
S_X, S_MP, S_FR, S_K, S_MBEFORE = 0, 1, 2, 3, 4

# Output columns.
F_TIME, F_MIN, F_MIN_TIME, F_X, F_RATE, F_V, F_H = 0, 1, 2, 3, 4, 5, 6
F_SIZE = 7
I_STATUS, I_ACCEPTED, I_REJECTED = 0, 1, 2
I_SIZE = 3


def normal_path(path: str) -> str:
    """``"parachute.sections[0].friction"`` -> ``"parachute.sections.0.friction"``."""
    return ".".join(re.findall(r"\w+", path))


def _get(case: dict, path: str, default):
    data = case
    for token in path.split("."):
        if not isinstance(data, dict) or token not in data:
            if default is None:
                raise ValueError(f"the case has no {path}")
            return default
        data = data[token]
    return data


def case_parameters(
    case: dict,
    system: str | None = None,
    *,
    rtol: float | None = None,
    atol: float | None = None,
) -> np.ndarray:
    """The parameter vector of a case-file dict (as from ``tomllib.loads``) run with
    ``system`` (default ``deployment.system``); ``rtol``/``atol`` override the
    case's ``[simulation]``. Refuses what the peer does not cover."""
    system = system if system is not None else case["deployment"]["system"]
    if system not in SYSTEMS:
        raise ValueError(f"unknown system {system!r}")
    if system not in case:
        raise ValueError(f"the case has no [{system}] table")
    model = case.get("atmosphere", {}).get("model", "constant")
    if model != "constant":
        raise ValueError(
            f"atmosphere model {model!r}: the Numba peer covers the constant "
            "atmosphere only"
        )
    sections = case["parachute"]["sections"]
    if not sections:
        raise ValueError("the case has no parachute sections")
    head = np.empty(P_SECTIONS)
    for i, (name, path, default) in enumerate(HEAD):
        if name == "system":
            head[i] = SYSTEMS.index(system)
        elif name == "n_sections":
            head[i] = len(sections)
        else:
            # The run's own system table is read whole; the others' values are
            # not read (zeros where the table is absent).
            table = path.split(".")[0]
            head[i] = float(_get(case, path, None if table == system else default))
    if rtol is not None:
        head[P_RTOL] = rtol
    if atol is not None:
        head[P_ATOL] = atol
    rows = []
    for s in sections:
        if float(s["length"]) <= 0.0:
            raise ValueError("section lengths must be positive")
        rows.append([float(s[key]) for key in SECTION_KEYS])
    return np.concatenate([head, np.asarray(rows).ravel()])


def parameter_column(case: dict, path: str) -> int | None:
    """The column of the parameter vector that holds ``path`` (None for a path
    the model does not read, e.g. ``mortar.stroke``); refuses an unknown path."""
    key = normal_path(path)
    if key in UNREAD:
        return None
    if key in COLUMNS and HEAD[COLUMNS[key]][1] is not None:
        return COLUMNS[key]
    found = re.fullmatch(r"parachute\.sections\.(\d+)\.(\w+)", key)
    n = len(case["parachute"]["sections"])
    if found and int(found[1]) < n and found[2] in SECTION_KEYS:
        return P_SECTIONS + 4 * int(found[1]) + SECTION_KEYS.index(found[2])
    raise ValueError(f"the Numba peer does not model parameter {path!r}")


def sample_parameters(
    case: dict, samples: dict, system: str | None = None, **tolerances
) -> np.ndarray:
    """The (N, P) parameter array of N samples: the case's vector with each
    dispersed path's column (``samples``: path -> N values) set."""
    base = case_parameters(case, system, **tolerances)
    count = len(next(iter(samples.values())))
    params = np.tile(base, (count, 1))
    for path, values in samples.items():
        column = parameter_column(case, path)
        if column is not None:
            params[:, column] = np.asarray(values, dtype=float)
    if np.any(params[:, P_SECTIONS::4] <= 0.0):
        raise ValueError("section lengths must be positive")
    return params


def draw_samples(case: dict, count: int, seed: int = 0) -> dict[str, np.ndarray]:
    """``count`` draws of the case's ``[[dispersions]]`` with numpy (path ->
    values): normal (``std`` or ``relative_std``), uniform (``low``, ``high``),
    lognormal (``nominal exp(s Z)``, ``s = sqrt(log(1 + relative_std^2))``),
    truncated_normal (normal redrawn outside ``[low, high]``). Not deployjax's
    random numbers (its samples are other ones), and not truncated to the
    parameters' physical ranges as deployjax's are."""
    rng = np.random.default_rng(seed)
    out = {}
    for d in case.get("dispersions", []):
        path = d["parameter"]
        nominal = _nominal(case, path)
        kind = d["distribution"]
        if kind in ("normal", "truncated_normal"):
            std = (
                float(d["std"])
                if "std" in d
                else float(d["relative_std"]) * abs(nominal)
            )
            values = rng.normal(nominal, std, count)
            if kind == "truncated_normal":
                low, high = float(d["low"]), float(d["high"])
                bad = (values < low) | (values > high)
                while np.any(bad):
                    values[bad] = rng.normal(nominal, std, int(bad.sum()))
                    bad = (values < low) | (values > high)
        elif kind == "uniform":
            values = rng.uniform(float(d["low"]), float(d["high"]), count)
        elif kind == "lognormal":
            s = math.sqrt(math.log1p(float(d["relative_std"]) ** 2))
            values = nominal * np.exp(s * rng.standard_normal(count))
        else:
            raise ValueError(f"distribution {kind!r} is not drawn by the peer")
        out[path] = values
    return out


def _nominal(case: dict, path: str) -> float:
    data = case
    for token in re.findall(r"\w+", path):
        data = data[int(token)] if token.isdigit() else data[token]
    return float(data)


# --------------------------------------------------------------------------------------
# The compiled model and integrator.
# --------------------------------------------------------------------------------------

# Dormand-Prince 5(4) (Hairer's dopri5): nodes, stages, the error weights (5th
# order minus embedded 4th) and the dense output's weights.
A21 = 1.0 / 5.0
A31, A32 = 3.0 / 40.0, 9.0 / 40.0
A41, A42, A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
A51, A52, A53, A54 = (
    19372.0 / 6561.0,
    -25360.0 / 2187.0,
    64448.0 / 6561.0,
    -212.0 / 729.0,
)
A61, A62, A63 = 9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0
A64, A65 = 49.0 / 176.0, -5103.0 / 18656.0
A71, A73, A74 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0
A75, A76 = -2187.0 / 6784.0, 11.0 / 84.0
C2, C3, C4, C5 = 0.2, 0.3, 0.8, 8.0 / 9.0
E1, E3, E4 = 71.0 / 57600.0, -71.0 / 16695.0, 71.0 / 1920.0
E5, E6, E7 = -17253.0 / 339200.0, 22.0 / 525.0, -1.0 / 40.0
DD1, DD3 = -12715105075.0 / 11282082432.0, 87487479700.0 / 32700410799.0
DD4, DD5 = -10690763975.0 / 1880347072.0, 701980252875.0 / 199316789632.0
DD6, DD7 = -1453857185.0 / 822651844.0, 69997945.0 / 29380423.0

# diffrax's PIDController defaults (an I controller) and its error order for a
# 5th-order method (order + 1).
SAFETY, FACTOR_MIN, FACTOR_MAX, ERROR_ORDER = 0.9, 0.2, 10.0, 6.0
EPS = 2.220446049250313e-16


@njit(cache=True)
def _derive(p):
    """Derived values and the per-section table of one parameter vector."""
    n = int(p[P_N])
    sec = np.empty((5, n + 1))
    x = 0.0
    before = 0.0
    for k in range(n):
        length = p[P_SECTIONS + 4 * k]
        mass = p[P_SECTIONS + 4 * k + 1]
        sec[S_X, k] = x
        sec[S_MP, k] = mass / length
        sec[S_FR, k] = p[P_SECTIONS + 4 * k + 2]
        sec[S_K, k] = p[P_SECTIONS + 4 * k + 3]
        sec[S_MBEFORE, k] = before
        x += length
        before += mass
    sec[S_X, n] = x
    for row in range(1, 5):
        sec[row, n] = 0.0
    d = np.zeros(D_SIZE)
    system = int(p[P_SYSTEM])
    sin_gamma = math.sin(math.radians(p[P_GAMMA]))
    d[D_MV] = p[P_MV]
    d[D_CDAV] = p[P_CDAV]
    d[D_SING] = sin_gamma
    d[D_GSIN] = p[P_G] * sin_gamma
    d[D_RHO] = p[P_RHO]
    d[D_PRESSURE] = p[P_PRESSURE]
    d[D_AB] = p[P_AB]
    d[D_MTOT] = before
    d[D_MB] = p[P_MB]
    xi = 0.0
    cda_ext = 0.0
    if system == 0:
        rate0 = p[P_MORTAR_RATE]
    elif system == 1:
        rate0 = p[P_DROGUE_RATE]
        xi = p[P_DROGUE_XI]
        cda_ext = p[P_DROGUE_CDA]
        d[D_MEXT0] = p[P_DROGUE_MASS]
    else:
        rate0 = p[P_ROCKET_RATE]
        xi = p[P_ROCKET_XI]
        cda_ext = p[P_ROCKET_CDA]
        impulse = p[P_IMPULSE]
        thrust = p[P_THRUST]
        isp = p[P_ISP]
        d[D_MEXT0] = impulse / (p[P_ZETA] * isp * G0)
        if thrust > 0.0:
            d[D_TB] = impulse / thrust
            d[D_MDOT] = thrust / (isp * G0)
            d[D_THRUST] = thrust
    d[D_PULL] = xi * cda_ext + p[P_ETA] * p[P_CDAB]
    return d, sec, n, rate0


@njit(cache=True)
def _rhs(d, sec, k, t, y, burning, out):
    """(xdot, xddot, vdot, hdot) of eqs. (1), (2), (8), (A5) in section k."""
    xd = y[1]
    v = y[2]
    mp = sec[S_MP, k]
    m_u = sec[S_MBEFORE, k] + mp * (y[0] - sec[S_X, k])
    big_m = d[D_MV] + m_u
    m_e = (d[D_MTOT] - m_u) + d[D_MB] + (d[D_MEXT0] - d[D_MDOT] * min(t, d[D_TB]))
    q = 0.5 * d[D_RHO] * v * v
    kx = sec[S_K, k] * xd
    f_re = sec[S_FR, k] + d[D_PRESSURE] * d[D_AB] * kx / (1.0 + kx)
    pull = d[D_PULL] * q
    if burning:
        pull += d[D_THRUST]
    common = d[D_CDAV] * q / big_m + mp * xd * xd / big_m
    out[0] = xd
    out[1] = pull / m_e - (common + (1.0 / big_m + 1.0 / m_e) * f_re)
    out[2] = -(common + f_re / big_m + d[D_GSIN])
    out[3] = v * d[D_SING]


@njit(cache=True)
def _tension(d, sec, k, y):
    """T_V of eq. (4) (vdot from eq. 2), as the reference writes it."""
    xd = y[1]
    mp = sec[S_MP, k]
    m_u = sec[S_MBEFORE, k] + mp * (y[0] - sec[S_X, k])
    big_m = d[D_MV] + m_u
    q = 0.5 * d[D_RHO] * y[2] * y[2]
    kx = sec[S_K, k] * xd
    f_re = sec[S_FR, k] + d[D_PRESSURE] * d[D_AB] * kx / (1.0 + kx)
    vdot = -(d[D_CDAV] * q / big_m + mp * xd * xd / big_m + f_re / big_m + d[D_GSIN])
    return mp * xd * xd + f_re + m_u * (vdot + d[D_GSIN])


@njit(cache=True)
def _tension_rate(d, sec, k, y, dy):
    """The gradient of T_V (written T_V = m_v D / M - (CDA)_v q, with D = (CDA)_v q
    + m' xdot^2 + F_re) along ``dy``: dT_V/dt for dy = dy/dt."""
    xd = y[1]
    v = y[2]
    mp = sec[S_MP, k]
    m_u = sec[S_MBEFORE, k] + mp * (y[0] - sec[S_X, k])
    big_m = d[D_MV] + m_u
    q = 0.5 * d[D_RHO] * v * v
    kk = sec[S_K, k]
    kx = kk * xd
    pa = d[D_PRESSURE] * d[D_AB]
    f_re = sec[S_FR, k] + pa * kx / (1.0 + kx)
    drag = d[D_CDAV] * q + mp * xd * xd + f_re
    ratio = d[D_MV] / big_m
    dx = -ratio * drag * mp / big_m
    dxd = ratio * (2.0 * mp * xd + pa * kk / ((1.0 + kx) * (1.0 + kx)))
    dv = (ratio - 1.0) * d[D_CDAV] * d[D_RHO] * v
    return dx * dy[0] + dxd * dy[1] + dv * dy[2]


@njit(cache=True)
def _rms_scaled(a, y0, y1, rtol, atol):
    total = 0.0
    for i in range(4):
        scale = atol + rtol * max(abs(y0[i]), abs(y1[i]))
        total += (a[i] / scale) ** 2
    return math.sqrt(total / 4.0)


@njit(cache=True)
def _initial_step(d, sec, k, t, y, f0, burning, rtol, atol, ytmp, ftmp):
    """diffrax's initial step (``PIDController``, ``dt0=None``; Hairer's rule)."""
    d0 = _rms_scaled(y, y, y, rtol, atol)
    d1 = _rms_scaled(f0, y, y, rtol, atol)
    if d0 < 1e-5 or d1 < 1e-5:
        h0 = 1e-6
    else:
        h0 = 0.01 * (d0 / d1)
    for i in range(4):
        ytmp[i] = y[i] + h0 * f0[i]
    _rhs(d, sec, k, t + h0, ytmp, burning, ftmp)
    for i in range(4):
        ftmp[i] -= f0[i]
    d2 = _rms_scaled(ftmp, y, y, rtol, atol) / h0
    max_d = max(d1, d2)
    if max_d <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max_d) ** (1.0 / ERROR_ORDER)
    return min(100.0 * h0, h1)


@njit(cache=True)
def _dp5_step(d, sec, k, t, y, h, burning, kk, y1, yt, rtol, atol):
    """One DP5 step from (t, y) with kk[0] = f(t, y): the candidate y1, kk[1..6]
    the stages (kk[6] = f(t + h, y1)), and the scaled RMS error."""
    for i in range(4):
        yt[i] = y[i] + h * A21 * kk[0, i]
    _rhs(d, sec, k, t + C2 * h, yt, burning, kk[1])
    for i in range(4):
        yt[i] = y[i] + h * (A31 * kk[0, i] + A32 * kk[1, i])
    _rhs(d, sec, k, t + C3 * h, yt, burning, kk[2])
    for i in range(4):
        yt[i] = y[i] + h * (A41 * kk[0, i] + A42 * kk[1, i] + A43 * kk[2, i])
    _rhs(d, sec, k, t + C4 * h, yt, burning, kk[3])
    for i in range(4):
        yt[i] = y[i] + h * (
            A51 * kk[0, i] + A52 * kk[1, i] + A53 * kk[2, i] + A54 * kk[3, i]
        )
    _rhs(d, sec, k, t + C5 * h, yt, burning, kk[4])
    for i in range(4):
        yt[i] = y[i] + h * (
            A61 * kk[0, i]
            + A62 * kk[1, i]
            + A63 * kk[2, i]
            + A64 * kk[3, i]
            + A65 * kk[4, i]
        )
    _rhs(d, sec, k, t + h, yt, burning, kk[5])
    for i in range(4):
        y1[i] = y[i] + h * (
            A71 * kk[0, i]
            + A73 * kk[2, i]
            + A74 * kk[3, i]
            + A75 * kk[4, i]
            + A76 * kk[5, i]
        )
    _rhs(d, sec, k, t + h, y1, burning, kk[6])
    total = 0.0
    for i in range(4):
        error = h * (
            E1 * kk[0, i]
            + E3 * kk[2, i]
            + E4 * kk[3, i]
            + E5 * kk[4, i]
            + E6 * kk[5, i]
            + E7 * kk[6, i]
        )
        scale = atol + rtol * max(abs(y[i]), abs(y1[i]))
        total += (error / scale) ** 2
    return math.sqrt(total / 4.0)


@njit(cache=True)
def _dense(y, y1, kk, h, r):
    """The coefficients of the DP5 dense output of the last step (order 4)."""
    for i in range(4):
        diff = y1[i] - y[i]
        bspl = h * kk[0, i] - diff
        r[0, i] = y[i]
        r[1, i] = diff
        r[2, i] = bspl
        r[3, i] = diff - h * kk[6, i] - bspl
        r[4, i] = h * (
            DD1 * kk[0, i]
            + DD3 * kk[2, i]
            + DD4 * kk[3, i]
            + DD5 * kk[4, i]
            + DD6 * kk[5, i]
            + DD7 * kk[6, i]
        )


@njit(cache=True)
def _interpolate(r, theta, out, slope):
    """The dense output at ``theta`` in [0, 1] and its derivative in theta."""
    u = 1.0 - theta
    for i in range(4):
        a = r[3, i] + u * r[4, i]
        b = r[2, i] + theta * a
        c = r[1, i] + u * b
        out[i] = r[0, i] + theta * c
        db = a - theta * r[4, i]
        dc = -b + u * db
        slope[i] = c + theta * dc


@njit(cache=True)
def _component(r, i, theta):
    """Component i of the dense output at theta, and its derivative in theta."""
    u = 1.0 - theta
    a = r[3, i] + u * r[4, i]
    b = r[2, i] + theta * a
    c = r[1, i] + u * b
    db = a - theta * r[4, i]
    return r[0, i] + theta * c, c + theta * (-b + u * db)


@njit(cache=True)
def _locate(r, i, target, sign, end, tolerance):
    """The theta in [0, end] where component i of the dense output crosses
    ``target`` (``sign`` (y_i - target) rising from <= 0 at 0 to >= 0 at ``end``):
    Newton's method on the interpolant, safeguarded by the bracket (bisection when
    a Newton step leaves it), to ``|y_i - target| <= tolerance``."""
    lo = 0.0
    hi = end
    g_lo = sign * (r[0, i] - target)
    g_hi = sign * (_component(r, i, end)[0] - target)
    if g_lo >= 0.0:
        return 0.0
    if g_hi <= 0.0:
        return end
    theta = lo - g_lo * (hi - lo) / (g_hi - g_lo)
    for _ in range(60):
        value, slope = _component(r, i, theta)
        g = sign * (value - target)
        if abs(g) <= tolerance:
            return theta
        if g < 0.0:
            lo = theta
        else:
            hi = theta
        gd = sign * slope
        step = theta - g / gd if gd != 0.0 else -1.0
        if not (lo < step < hi):
            step = 0.5 * (lo + hi)
        if hi - lo <= 4.0 * EPS:
            return theta
        theta = step
    return theta


@njit(cache=True)
def _interior_minimum(d, sec, k, r, b, sa, sb, yt, dy):
    """The minimum of T_V on the dense output between theta = 0 and b, where
    dT_V/dtheta goes from sa < 0 to sb > 0: the zero of the rate by the Illinois
    method. Returns (T_V, theta)."""
    a = 0.0
    side = 0
    c = 0.5 * b
    for _ in range(80):
        c = b - sb * (b - a) / (sb - sa)
        if not (a < c < b):
            c = 0.5 * (a + b)
        _interpolate(r, c, yt, dy)
        sc = _tension_rate(d, sec, k, yt, dy)
        if sc == 0.0:
            break
        if sc < 0.0:
            a = c
            sa = sc
            if side == -1:
                sb *= 0.5
            side = -1
        else:
            b = c
            sb = sc
            if side == 1:
                sa *= 0.5
            side = 1
        if b - a <= 1e-10:
            break
    _interpolate(r, c, yt, dy)
    return _tension(d, sec, k, yt), c


@njit(cache=True)
def _simulate(p, out_f, out_i, row):
    """One deployment of parameter vector p; its results in row ``row``."""
    d, sec, n, rate0 = _derive(p)
    rtol = p[P_RTOL]
    atol = p[P_ATOL]
    max_steps = int(p[P_MAXSTEPS])
    time_limit = p[P_TLIM]
    burn_time = d[D_TB]
    y = np.empty(4)
    y[0] = 0.0
    y[1] = rate0
    y[2] = p[P_V0]
    y[3] = p[P_H0]
    kk = np.empty((7, 4))
    y1 = np.empty(4)
    yt = np.empty(4)
    dy = np.empty(4)
    r = np.empty((5, 4))
    t = 0.0
    k = 0
    burning = int(p[P_SYSTEM]) == 2 and burn_time > 0.0
    _rhs(d, sec, k, t, y, burning, kk[0])
    t_min = _tension(d, sec, k, y)
    t_min_time = 0.0
    status = -1
    accepted = 0
    rejected = 0
    if y[1] <= 0.0 and kk[0, 1] <= 0.0:
        status = STALL  # not moving, not accelerating outwards
    new_segment = True
    h = 0.0
    t_stop = time_limit
    edge = 0.0
    segment_steps = 0
    rate_prev = 0.0
    while status < 0:
        if new_segment:
            t_stop = min(burn_time, time_limit) if burning else time_limit
            edge = sec[S_X, k + 1]
            h = _initial_step(d, sec, k, t, y, kk[0], burning, rtol, atol, yt, dy)
            rate_prev = _tension_rate(d, sec, k, y, kk[0])
            segment_steps = 0
            new_segment = False
        if segment_steps >= max_steps or not (h > 0.0) or not math.isfinite(h):
            status = SOLVER_FAILURE
            break
        segment_steps += 1
        last = t + h >= t_stop - 100.0 * EPS * abs(t_stop)
        step = t_stop - t if last else h
        error = _dp5_step(d, sec, k, t, y, step, burning, kk, y1, yt, rtol, atol)
        if not (error < 1.0):
            rejected += 1
            if math.isfinite(error):
                factor = SAFETY * error ** (-1.0 / ERROR_ORDER)
                factor = min(max(factor, FACTOR_MIN), SAFETY)
            else:
                factor = FACTOR_MIN
            h = step * factor
            continue
        accepted += 1
        if error == 0.0:
            factor = FACTOR_MAX
        else:
            factor = min(max(SAFETY * error ** (-1.0 / ERROR_ORDER), 1.0), FACTOR_MAX)
        # Events inside the step: the section's end, a stall (the earlier). x rises
        # while xdot > 0: after a stall inside the step it falls, and may be back
        # below the section's end at the step's end; so where the step stalls, the
        # section's end is looked for up to the stall.
        theta = 2.0
        kind = 0
        dense = False
        if y[1] >= 0.0 and y1[1] <= 0.0:
            _dense(y, y1, kk, step, r)
            dense = True
            theta = _locate(r, 1, 0.0, -1.0, 1.0, RATE_TOLERANCE)
            kind = 2
            if _component(r, 0, theta)[0] >= edge:
                theta = _locate(r, 0, edge, 1.0, theta, LENGTH_TOLERANCE)
                kind = 1
        elif y1[0] >= edge:
            _dense(y, y1, kk, step, r)
            dense = True
            theta = _locate(r, 0, edge, 1.0, 1.0, LENGTH_TOLERANCE)
            kind = 1
        if kind:
            _interpolate(r, theta, y1, dy)  # the state at the event
            rate_end = _tension_rate(d, sec, k, y1, dy)  # per unit theta
            if rate_prev < 0.0 and rate_end > 0.0:
                value, at = _interior_minimum(
                    d, sec, k, r, theta, rate_prev * step, rate_end, yt, dy
                )
                if value < t_min:
                    t_min = value
                    t_min_time = t + at * step
            t = t + theta * step
            if kind == 1:
                y1[0] = edge
            for i in range(4):
                y[i] = y1[i]
            value = _tension(d, sec, k, y)
            if value < t_min:
                t_min = value
                t_min_time = t
            if kind == 2:
                status = STALL
            elif k == n - 1:
                status = FULL_STRETCH
            else:
                k += 1
                value = _tension(d, sec, k, y)
                if value < t_min:
                    t_min = value
                    t_min_time = t
                _rhs(d, sec, k, t, y, burning, kk[0])
                new_segment = True
            continue
        rate_end = _tension_rate(d, sec, k, y1, kk[6])
        if rate_prev < 0.0 and rate_end > 0.0:
            if not dense:
                _dense(y, y1, kk, step, r)
            value, at = _interior_minimum(
                d, sec, k, r, 1.0, rate_prev * step, rate_end * step, yt, dy
            )
            if value < t_min:
                t_min = value
                t_min_time = t + at * step
        value = _tension(d, sec, k, y1)
        t = t_stop if last else t + step
        if value < t_min:
            t_min = value
            t_min_time = t
        for i in range(4):
            y[i] = y1[i]
            kk[0, i] = kk[6, i]
        rate_prev = rate_end
        h = step * factor
        if last:
            if burning and t_stop == burn_time and burn_time < time_limit:
                burning = False  # burnout: the thrust ends, a new segment
                _rhs(d, sec, k, t, y, burning, kk[0])
                new_segment = True
            else:
                status = TIME_LIMIT
    out_f[row, F_TIME] = t
    out_f[row, F_MIN] = t_min
    out_f[row, F_MIN_TIME] = t_min_time
    out_f[row, F_X] = y[0]
    out_f[row, F_RATE] = y[1]
    out_f[row, F_V] = y[2]
    out_f[row, F_H] = y[3]
    out_i[row, I_STATUS] = status
    out_i[row, I_ACCEPTED] = accepted
    out_i[row, I_REJECTED] = rejected


@njit(cache=True)
def _batch(params):
    count = params.shape[0]
    out_f = np.empty((count, F_SIZE))
    out_i = np.empty((count, I_SIZE), dtype=np.int64)
    for row in range(count):
        _simulate(params[row], out_f, out_i, row)
    return out_f, out_i


@njit(cache=True, parallel=True)
def _batch_parallel(params):
    count = params.shape[0]
    out_f = np.empty((count, F_SIZE))
    out_i = np.empty((count, I_SIZE), dtype=np.int64)
    for row in prange(count):
        _simulate(params[row], out_f, out_i, row)
    return out_f, out_i


# --------------------------------------------------------------------------------------
# The Python entry points.
# --------------------------------------------------------------------------------------


def _needs_numba() -> None:
    if numba is None:
        raise ImportError("the Numba peer needs numba (pip install numba)")


def _checked(params) -> np.ndarray:
    params = np.ascontiguousarray(np.atleast_2d(params), dtype=np.float64)
    if params.ndim != 2 or params.shape[1] < P_SECTIONS + 4:
        raise ValueError("params: an (N, P) array of parameter vectors")
    n = params[:, P_N]
    if np.any(n != n[0]) or params.shape[1] != P_SECTIONS + 4 * int(n[0]):
        raise ValueError("params: every row must have the same sections")
    return params


def _result(out_f: np.ndarray, out_i: np.ndarray) -> dict:
    return {
        "status": out_i[:, I_STATUS].copy(),
        "deployment_time": out_f[:, F_TIME].copy(),
        "min_tension": out_f[:, F_MIN].copy(),
        "min_tension_time": out_f[:, F_MIN_TIME].copy(),
        "deployed_length": out_f[:, F_X].copy(),
        "rate_at_end": out_f[:, F_RATE].copy(),
        "velocity_at_end": out_f[:, F_V].copy(),
        "altitude_at_end": out_f[:, F_H].copy(),
        "accepted": out_i[:, I_ACCEPTED].copy(),
        "rejected": out_i[:, I_REJECTED].copy(),
    }


def simulate_batch(params) -> dict:
    """Each row of ``params`` (:func:`sample_parameters`) simulated, one after the
    other in this thread: a dict of per-sample arrays (see the module's doc)."""
    _needs_numba()
    return _result(*_batch(_checked(params)))


#: Samples per chunk that a thread takes at a time (``numba.set_parallel_chunksize``):
#: the samples' costs differ, and a core may be shared with other work, so the
#: threads take chunks as they finish instead of a fixed half each.
PARALLEL_CHUNK = 1024


def _run_parallel(params: np.ndarray, threads: int | None):
    if threads is not None:
        numba.set_num_threads(int(threads))
    previous = numba.set_parallel_chunksize(PARALLEL_CHUNK)
    try:
        return _batch_parallel(params)
    finally:
        numba.set_parallel_chunksize(previous)


def simulate_batch_parallel(params, threads: int | None = None) -> dict:
    """:func:`simulate_batch` over ``threads`` threads (``numba.prange`` in chunks
    of `PARALLEL_CHUNK` samples; ``numba.set_num_threads``; default numba's
    current count). The results are those of :func:`simulate_batch`, bitwise."""
    _needs_numba()
    return _result(*_run_parallel(_checked(params), threads))


def simulate(case: dict, system: str | None = None, **tolerances) -> dict:
    """One run of a case-file dict: the results as Python scalars, ``status`` by
    name."""
    out = simulate_batch(case_parameters(case, system, **tolerances))
    result = {key: value[0].item() for key, value in out.items()}
    result["status"] = STATUS_NAMES[result["status"]]
    return result


def failures(result: dict, case: dict) -> dict[str, np.ndarray]:
    """Per-sample failures by the rule of ``reference_monte_carlo``."""
    limits = case.get("constraints", {})
    required = limits.get("min_tension", 0.0)
    latest = limits.get("max_deployment_time", 2.0)
    slack = np.asarray(result["min_tension"]) < required
    status = np.asarray(result["status"])
    stall = (
        status != FULL_STRETCH
        if status.dtype.kind in "iu"
        else status != "full_stretch"
    )
    late = np.asarray(result["deployment_time"]) > latest
    return {"slack": slack, "stall": stall, "late": late, "any": slack | stall | late}


def counts(result: dict, case: dict) -> dict:
    """Samples by status and by failure mode."""
    status = np.asarray(result["status"])
    out = {name: int(np.sum(status == code)) for code, name in enumerate(STATUS_NAMES)}
    out.update({mode: int(f.sum()) for mode, f in failures(result, case).items()})
    return out


def read_samples_csv(path, case: dict) -> dict[str, np.ndarray]:
    """The dispersed values of a ``deployjax montecarlo --samples`` CSV (path ->
    values), in sample order."""
    paths = [d["parameter"] for d in case.get("dispersions", [])]
    with open(path, encoding="utf-8") as f:
        header = f.readline().strip().split(",")
    missing = [p for p in paths if p not in header]
    if missing:
        raise ValueError(f"{path}: no column for {missing}")
    columns = [header.index(p) for p in ["index", *paths]]
    table = np.loadtxt(path, delimiter=",", skiprows=1, usecols=columns, ndmin=2)
    if not np.array_equal(table[:, 0], np.arange(len(table))):
        raise ValueError(f"{path}: the rows are not samples 0, 1, ... in order")
    return {p: table[:, j + 1] for j, p in enumerate(paths)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("case", nargs="?", help="TOML case (default: dispersed.toml)")
    parser.add_argument("--system", choices=SYSTEMS)
    parser.add_argument(
        "--samples", metavar="FILE.csv", help="the samples of a deployjax CSV"
    )
    parser.add_argument("-n", type=int, default=10000, help="numpy draws (10000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="threads (1)")
    parser.add_argument("--results", metavar="FILE.npz", help="per-sample results")
    args = parser.parse_args(argv)
    if numba is None:
        print("numba is not installed (pip install numba): skipped", file=sys.stderr)
        print(json.dumps({"skipped": "numba is not installed"}))
        return 1
    case = tomllib.loads(Path(args.case or DISPERSED_CASE).read_text())
    if args.samples:
        samples = read_samples_csv(args.samples, case)
    else:
        samples = draw_samples(case, args.n, args.seed)
    params = _checked(sample_parameters(case, samples, args.system))

    def run(p):
        return _batch(p) if args.threads == 1 else _run_parallel(p, args.threads)

    start = time.perf_counter()
    run(params[:1])  # numba's compilation, or its cache's load
    load = time.perf_counter() - start
    start = time.perf_counter()
    result = _result(*run(params))
    seconds = time.perf_counter() - start
    if args.results:
        np.savez(args.results, **result)
    print(
        json.dumps(
            {
                "samples": len(params),
                "threads": args.threads,
                "threading_layer": numba.threading_layer()
                if args.threads > 1
                else None,
                "simulation_s": seconds,
                "rate": len(params) / seconds,
                "load_s": load,
                "counts": counts(result, case),
                "accepted_steps_mean": float(result["accepted"].mean()),
                "rejected_steps_mean": float(result["rejected"].mean()),
                "numba": numba.__version__,
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
