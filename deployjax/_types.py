"""Type aliases shared across deployjax."""

from jaxtyping import Array, ArrayLike, Bool, Float, Int

#: A real scalar held as a JAX array (a leaf of a parameter pytree).
FloatScalar = Float[Array, ""]
#: Anything that converts to a real scalar: a Python float, a NumPy or JAX scalar.
FloatScalarLike = float | int | Float[ArrayLike, ""]
#: A boolean scalar array.
BoolScalar = Bool[Array, ""]
#: An integer scalar array.
IntScalar = Int[Array, ""]
#: The ODE state ``(x, rate, vehicle_velocity, altitude)``: deployed distance (m),
#: deployment rate dx/dt (m/s), vehicle speed (m/s), altitude (m).
State = Float[Array, "4"]

__all__ = [
    "Array",
    "ArrayLike",
    "BoolScalar",
    "Float",
    "FloatScalar",
    "FloatScalarLike",
    "IntScalar",
    "State",
]
