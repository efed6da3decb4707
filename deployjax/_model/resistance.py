"""The packed parachute's resistance to unfurling, eq. (8) and appendix B."""

import jax.numpy as jnp

from .._types import FloatScalar, FloatScalarLike


def unfurling_resistance(
    rate: FloatScalarLike,
    ambient_pressure: FloatScalarLike,
    bag_area: FloatScalarLike,
    friction: FloatScalarLike,
    pressure_parameter: FloatScalarLike,
) -> FloatScalar:
    """F_re = F_fr + p_inf A_b K xdot / (1 + K xdot), eq. (8) (N).

    The second term is the pressure force of the low-pressure region behind the
    unfurling layer, with the internal pressure p_i = p_inf / (1 + K xdot) of
    appendix B (eq. B5).

    Args:
        rate: deployment rate xdot (m/s), >= 0.
        ambient_pressure: free-stream static pressure p_inf (Pa).
        bag_area: bag cross-section A_b (m^2).
        friction: F_fr (N).
        pressure_parameter: K (s/m).
    """
    # Arrays first: mypy types arithmetic on FloatScalarLike as that of any ArrayLike
    # (complex numbers included), which is very slow to check.
    rate, ambient_pressure, bag_area, friction, pressure_parameter = (
        jnp.asarray(value)
        for value in (rate, ambient_pressure, bag_area, friction, pressure_parameter)
    )
    k_rate = pressure_parameter * rate
    return friction + ambient_pressure * bag_area * k_rate / (1.0 + k_rate)
