"""Hardware weights and reaction loads of the three deployment systems.

The mortar weight model is an empirical fit to the one table of mortar weights in
TN D-5619 (Planetary Entry Parachute Program mortars); the drogue and the extractor
rocket are weighed by the report's eqs. (11) and (12), and the reaction load on the
vehicle is eq. (9). See `deployjax._model.relations` for the equations themselves.

Weights are *Earth weights*, mass times standard gravity g0 = 9.80665 m/s^2,
whatever ``planet.gravity`` is: the report's table and eqs. (11)-(12) are in Earth
newtons (I_S in seconds is an exhaust velocity over g0), and a weight here is a
measure of hardware mass, not a force on the vehicle.

Everything is differentiable with respect to the case (``jax.grad`` of
``system_weight(case)["total"]`` gives the derivative with respect to every leaf).
"""

import equinox as eqx
import jax.numpy as jnp

from .._types import (
    BoolArray,
    BoolScalar,
    FloatArray,
    FloatLike,
    FloatScalar,
)
from .constants import STANDARD_GRAVITY
from .leaf import as_leaf

__all__ = [
    "CALIBRATED_EJECTION_VELOCITY",
    "CALIBRATED_PACK_WEIGHT",
    "MORTAR_WEIGHT_TABLE",
    "MortarWeightModel",
    "drogue_pack_weight",
    "dynamic_pressure_at_start",
    "main_pack_weight",
    "mortar_weight",
    "mortar_weight_extrapolating",
    "reaction_load",
    "system_weight",
    "system_weight_extrapolating",
    "weight_model",
]

#: The report's table of Planetary Entry Parachute Program mortars:
#: (parachute weight (N), ejection velocity (m/s), mortar weight (N)).
MORTAR_WEIGHT_TABLE: tuple[tuple[float, float, float], ...] = (
    (178.0, 38.0, 81.0),
    (289.0, 34.0, 111.0),
    (334.0, 40.0, 105.0),
)

#: Pack weights (N) the mortar weight model is calibrated for: the report's text
#: (175 to 325 N) joined with its table (178 to 334 N).
CALIBRATED_PACK_WEIGHT: tuple[float, float] = (175.0, 334.0)
#: Ejection velocities (m/s) the mortar weight model is calibrated for: the report's
#: text (35 to 40 m/s) joined with its table (34 to 40 m/s).
CALIBRATED_EJECTION_VELOCITY: tuple[float, float] = (34.0, 40.0)


def _least_squares_line(points) -> tuple[float, float]:
    """(intercept, slope) of the ordinary least-squares line y = a + b x."""
    n = len(points)
    mean_x = sum(x for x, _ in points) / n
    mean_y = sum(y for _, y in points) / n
    sxy = sum((x - mean_x) * (y - mean_y) for x, y in points)
    sxx = sum((x - mean_x) ** 2 for x, _ in points)
    slope = sxy / sxx
    return mean_y - slope * mean_x, slope


#: The calibrated (intercept (N), slope (N/N)) of the mortar weight model:
#: 111825/2149 = 52.0358 N and 378/2149 = 0.175896.
_CALIBRATED_INTERCEPT, _CALIBRATED_SLOPE = _least_squares_line(
    [(pack, mortar) for pack, _, mortar in MORTAR_WEIGHT_TABLE]
)


class MortarWeightModel(eqx.Module):
    """Mortar weight W_m = intercept + slope W_p, linear in the pack weight W_p.

    Calibration: the report says that, for the Planetary Entry Parachute Program's
    mortars (packs of 175-325 N ejected at 35-40 m/s), the mortar weight is
    essentially independent of the ejection velocity (the tube wall is at minimum
    gage, not sized by hoop stress) and depends on the tube volume, i.e. on the pack
    weight at a given packing density. The model is therefore a function of the pack
    weight alone: a straight line fitted by ordinary least squares to the report's
    three (parachute weight, mortar weight) pairs, (178, 81), (289, 111) and
    (334, 105) N, giving W_m = 52.04 N + 0.1759 W_p (residuals -2.3, +8.1, -5.8 N).
    The intercept stands for the fixed hardware (breech, gas generator, cover); a line
    through the origin misses the lightest mortar by 17 N. The fit is valid only in
    `CALIBRATED_PACK_WEIGHT` and `CALIBRATED_EJECTION_VELOCITY`; see
    [`mortar_weight_extrapolating`][deployjax.mortar_weight_extrapolating].

    A case can override the coefficients with an optional ``[mortar_weight]`` table
    (keys ``intercept``, N, and ``slope``, N/N); both are array leaves, so they can be
    differentiated and varied like any other parameter.

    Attributes:
        intercept: weight of a mortar for a weightless pack (N).
        slope: mortar weight per unit pack weight (N/N).
    """

    intercept: FloatScalar = eqx.field(converter=as_leaf, default=_CALIBRATED_INTERCEPT)
    slope: FloatScalar = eqx.field(converter=as_leaf, default=_CALIBRATED_SLOPE)


def mortar_weight(
    pack_weight: FloatLike, model: MortarWeightModel | None = None
) -> FloatArray:
    """W_m = intercept + slope W_p (N), the empirical mortar weight model.

    Calibrated on the report's table of mortar weights (section "Forced ejection
    systems"); see [`MortarWeightModel`][deployjax.MortarWeightModel]. Independent of
    the ejection velocity within the calibrated range; outside it (see
    [`mortar_weight_extrapolating`][deployjax.mortar_weight_extrapolating]) the value is
    an extrapolation.

    Args:
        pack_weight: weight of the pack the mortar ejects W_p (N, Earth weight).
        model: the coefficients; ``None`` for the calibrated ones.
    """
    if model is None:
        model = MortarWeightModel()
    return model.intercept + model.slope * pack_weight


def mortar_weight_extrapolating(
    pack_weight: FloatLike, ejection_velocity: FloatLike
) -> BoolArray:
    """Whether [`mortar_weight`][deployjax.mortar_weight] is used outside its calibrated
    range.

    True when the pack weight is outside `CALIBRATED_PACK_WEIGHT` (175 to
    334 N) or the ejection velocity outside `CALIBRATED_EJECTION_VELOCITY`
    (34 to 40 m/s), the ranges of the mortars the model was fitted to.

    Args:
        pack_weight: W_p (N, Earth weight).
        ejection_velocity: the mortar's design ejection velocity (m/s).
    """
    low_w, high_w = CALIBRATED_PACK_WEIGHT
    low_v, high_v = CALIBRATED_EJECTION_VELOCITY
    weight, velocity = jnp.asarray(pack_weight), jnp.asarray(ejection_velocity)
    return (
        (weight < low_w) | (weight > high_w) | (velocity < low_v) | (velocity > high_v)
    )


# --------------------------------------------------------------------------------------
# The weights of a case's systems.
# --------------------------------------------------------------------------------------


def _selected_system(case, system: str | None):
    """The system object of ``case`` named ``system`` (None: the case's own)."""
    from .systems import SYSTEMS

    if system is None:
        system = case.deployment.system
    if system not in SYSTEMS:
        raise ValueError(
            f"system must be None or one of {sorted(SYSTEMS)}, got {system!r}"
        )
    selected = getattr(case, system)
    if selected is None:
        raise ValueError(f"the case has no [{system}] table")
    return selected


def weight_model(case) -> MortarWeightModel:
    """The case's ``[mortar_weight]`` coefficients, else the calibrated ones."""
    model = getattr(case, "mortar_weight", None)
    return MortarWeightModel() if model is None else model


def main_pack_weight(case) -> FloatScalar:
    """(m_parachute + m_b) g0 (N): the Earth weight of the main pack a mortar ejects,
    the whole parachute in its bag."""
    return (case.parachute.total_mass + case.bag.mass) * STANDARD_GRAVITY


def drogue_pack_weight(case) -> FloatScalar:
    """m_d g0 (N): the Earth weight of the drogue, the pack of the drogue's mortar."""
    return case.drogue.mass * STANDARD_GRAVITY


def dynamic_pressure_at_start(case) -> FloatScalar:
    """q_inf = (1/2) rho(h) v_v^2 (Pa) at t = 0, from the case's atmosphere at
    ``flight.altitude`` and ``flight.velocity``: the q that sizes the drogue in
    eq. (11)."""
    density = case.atmosphere.density_at(case.flight.altitude)
    return 0.5 * density * case.flight.velocity**2


def system_weight(case, system: str | None = None) -> dict[str, FloatScalar]:
    """The hardware weight of a deployment system, by component (N, Earth weights).

    * ``"mortar"``: ``{"mortar", "total"}``; the mortar that ejects the main pack,
      [`mortar_weight`][deployjax.mortar_weight] of `main_pack_weight` (parachute plus
      bag).
    * ``"drogue"``: ``{"drogue", "drogue_mortar", "total"}``; the drogue canopy by
      eq. (11) with ``drogue.drag_area`` at `dynamic_pressure_at_start`, and the
      mortar that ejects the drogue, [`mortar_weight`][deployjax.mortar_weight] of
      `drogue_pack_weight` (the drogue mass in the case is its pack). A drogue
      pack is far lighter than the 175-334 N mortars the model was fitted to, so this
      term is an extrapolation (its intercept dominates); see
      [`system_weight_extrapolating`][deployjax.system_weight_extrapolating].
    * ``"rocket"``: ``{"rocket", "total"}``; the extractor rocket by eq. (12) from the
      ``[rocket]`` table.

    The main parachute, common to every system, is not included. The mortar weight
    coefficients are ``case.mortar_weight`` when the case has a ``[mortar_weight]``
    table, else the calibrated ones.

    Args:
        case: a [`Case`][deployjax.Case].
        system: ``"mortar"``, ``"drogue"`` or ``"rocket"`` (its table must be in the
            case); ``None`` for ``case.deployment.system``.
    """
    parts = _selected_system(case, system).hardware_weight(case)
    parts["total"] = sum(parts.values())
    return parts


def system_weight_extrapolating(
    case, system: str | None = None
) -> dict[str, BoolScalar]:
    """Which components of [`system_weight`][deployjax.system_weight] extrapolate the
    mortar weight model.

    Same keys as [`system_weight`][deployjax.system_weight]. A mortar component is
    flagged by [`mortar_weight_extrapolating`][deployjax.mortar_weight_extrapolating]
    with its pack weight and ejection velocity (``mortar.ejection_velocity`` for the
    main mortar, ``drogue.initial_rate`` for the drogue's mortar); the eq. (11) drogue
    and eq. (12) rocket carry no range in the report and are never flagged.
    ``"total"`` is true when any component is.
    """
    flags = _selected_system(case, system).weight_extrapolating(case)
    false = jnp.asarray(False)
    total = false
    for flag in flags.values():
        total = total | flag
    flags["total"] = total
    return flags


def reaction_load(case, system: str | None = None) -> FloatScalar:
    """Peak reaction load of a deployment system on the vehicle (N), eq. (9).

    * ``"mortar"``: eq. (9) with the main pack mass (parachute plus bag, kg),
      ``mortar.ejection_velocity`` and ``mortar.stroke``.
    * ``"drogue"``: eq. (9) for the drogue's mortar, with ``drogue.mass``,
      ``drogue.initial_rate`` and ``drogue.stroke`` (0.3 m when the case file leaves
      the optional key out; see [`Drogue`][deployjax.Drogue]).
    * ``"rocket"``: 0; an extractor rocket pulls the pack out by thrust and puts
      no ejection load on the vehicle (the report's "very light, if any").

    The case's ejection velocity (the deployment rate at t = 0) stands in for the
    ground-test (Delta v)_G: eq. (9) is the theoretical minimum load of a constant
    tube pressure, the same in flight as on the ground.

    Args:
        case: a [`Case`][deployjax.Case].
        system: as for [`system_weight`][deployjax.system_weight].
    """
    return _selected_system(case, system).reaction_load(case)
