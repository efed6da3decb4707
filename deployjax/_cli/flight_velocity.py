"""``deployjax flight-velocity``: a mortar's ejection velocity in flight from its ground test, eq. (10) and appendix D."""

import math
import sys

from .common import _EXIT_INFEASIBLE, _BadInput, _option_number, json_text

#: flight-velocity's options: (option, attribute, what it is, unit, zero allowed).
_FLIGHT_VELOCITY_OPTIONS = (
    (
        "--ground-pack-weight",
        "ground_pack_weight",
        "pack weight in the ground test (W_p)_G",
        "N",
        False,
    ),
    (
        "--flight-pack-weight",
        "flight_pack_weight",
        "pack weight in flight (W_p)_F",
        "N",
        False,
    ),
    (
        "--vehicle-weight",
        "vehicle_weight",
        "vehicle weight W_v, without the pack",
        "N",
        False,
    ),
    (
        "--ground-velocity",
        "ground_velocity",
        "ejection velocity measured in the ground test (Delta v)_G",
        "m/s",
        False,
    ),
    (
        "--ground-pressure",
        "ground_pressure",
        "ambient pressure of the ground test (p_inf)_G",
        "Pa",
        True,
    ),
    (
        "--flight-pressure",
        "flight_pressure",
        "ambient pressure in flight (p_inf)_F",
        "Pa",
        True,
    ),
    ("--bore-area", "bore_area", "mortar cross-section A_M", "m^2", False),
    ("--stroke", "stroke", "mortar stroke L", "m", False),
)


def _cmd_flight_velocity(args) -> int:

    values = {
        attribute: _option_number(option, getattr(args, attribute), allow_zero)
        for option, attribute, _, _, allow_zero in _FLIGHT_VELOCITY_OPTIONS
    }
    from .._model.relations import flight_ejection_feasible, flight_ejection_velocity

    too_large = _BadInput(
        "eq. (10) gives no finite velocity for these options: one of them is far too "
        "large or too small (a weight of 5e-324 N divides to infinity); give the "
        "weights in N, the pressures in Pa, the bore area in m^2 and the stroke in m"
    )
    try:
        feasible = bool(flight_ejection_feasible(**values))
        velocity = float(flight_ejection_velocity(**values))
    except (OverflowError, ZeroDivisionError):
        raise too_large from None
    if not math.isfinite(velocity):
        raise too_large
    if not feasible:
        print(
            f"deployjax {args.command}: infeasible: the mortar cannot eject the pack "
            "in flight (eq. 10: (Delta v)_G^2 + 2 [(p_inf)_G - (p_inf)_F] A_M L / "
            "(m_p)_G <= 0; the flight pressure exceeds the ground-test pressure by "
            "more than the ground-test energy per tube volume)",
            file=sys.stderr,
        )
        return _EXIT_INFEASIBLE
    if args.json:
        print(json_text({"flight_ejection_velocity": velocity}))
    else:
        print(f"flight ejection velocity: {velocity:.6g} m/s (eq. 10)")
    return 0


def _add_flight_velocity(commands) -> None:
    """The ``flight-velocity`` command."""
    flight = commands.add_parser(
        "flight-velocity",
        help="flight ejection velocity of a mortar from a ground test (eq. 10)",
        description=(
            "The ejection velocity (Delta v)_F a mortar gives in flight, relative to "
            "the vehicle, predicted from a vertical ground test by eq. (10) (= D6) of "
            "TN D-5619. Weights are Earth weights (mass = weight / 9.80665 m/s^2)."
        ),
        epilog=(
            "Exit status: 0 on success; 2 for a bad option value (one line on "
            "stderr naming the option); 1 when the mortar cannot eject the pack in "
            "flight (the braces of eq. 10 are <= 0: the flight ambient pressure is "
            "too high), with a one-line message on stderr and nothing on stdout."
        ),
    )
    for option, _, what, unit, allow_zero in _FLIGHT_VELOCITY_OPTIONS:
        flight.add_argument(
            option,
            required=True,
            metavar=unit.upper().replace("^", ""),
            help=f"{what} ({unit}; finite, {'>= 0' if allow_zero else '> 0'})",
        )
    flight.add_argument("--json", action="store_true", help="print JSON on stdout")
    flight.set_defaults(func=_cmd_flight_velocity)
