"""Type aliases shared across deployjax."""

from jaxtyping import Array, ArrayLike, Bool, Float, Int

#: A real scalar held as a JAX array (a leaf of a parameter pytree).
FloatScalar = Float[Array, ""]
#: Anything that converts to a real scalar: a Python float, a NumPy or JAX scalar.
FloatScalarLike = float | int | Float[ArrayLike, ""]
#: A real number or an array of them, for what acts elementwise (the report's
#: relations, the atmosphere models): any shape, the arguments broadcast together.
FloatLike = float | int | Float[ArrayLike, "..."]
#: What an elementwise function returns: the broadcast shape of its arguments.
FloatArray = Float[Array, "..."]
#: A boolean array of any shape (an elementwise test).
BoolArray = Bool[Array, "..."]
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
    "Bool",
    "BoolArray",
    "BoolScalar",
    "Float",
    "FloatArray",
    "FloatLike",
    "FloatScalar",
    "FloatScalarLike",
    "IntScalar",
    "State",
]
