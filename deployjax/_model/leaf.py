"""Conversion of numbers into the array leaves of a parameter pytree."""

import jax.numpy as jnp

from .._types import FloatArray, FloatLike, FloatScalar, FloatScalarLike


def as_leaf(value: FloatLike) -> FloatArray:
    """A number (or an array of them: a batch) as a floating JAX array (float64 when
    x64 is enabled).

    Every numeric parameter of a case is stored this way, never as a Python float,
    so that a jitted function traces it as an input: changing its value reuses the
    compiled code instead of recompiling.
    """
    return jnp.asarray(value, dtype=float)


def as_optional_leaf(value: FloatScalarLike | None) -> FloatScalar | None:
    """`as_leaf`, with ``None`` (an optional parameter left out) kept as ``None``."""
    return None if value is None else as_leaf(value)
