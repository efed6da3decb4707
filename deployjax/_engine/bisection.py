"""The root finder that places a segment's end: bisection to the last bits of the
time.

A segment ends at the first of two events, the section's end (x = end) and a stall
(rate = 0), located as the root of one condition, ``min(end - x, rate)``, which
falls through zero at whichever comes first (`deployjax.simulate_case`). One
scalar condition keeps the root finding and its implicit derivative scalar (no LAPACK
call, so the compiled program can be stored, `deployjax._runtime.store`), but it has a kink where
the two are equal: Newton's method fails when both approach zero together (a stall
just short of a section's end). Bisection of the step's bracket cannot fail, and run
until the bracket is two units in the last place of the time wide it is as accurate
as Newton's method was. The event time's derivative comes from the implicit
function theorem (optimistix), whatever root finder located it.
"""

from collections.abc import Callable
from typing import Any, ClassVar

import equinox as eqx
import jax.numpy as jnp
import optimistix as optx
from jaxtyping import PyTree

from .._types import Array, Bool, FloatScalar

__all__ = ["EventBisection"]


class _State(eqx.Module):
    lower: FloatScalar
    upper: FloatScalar
    error: FloatScalar


# mypy reads optimistix's eqx.AbstractVar fields (rtol, atol, norm) as dataclass fields
# without defaults, and so the defaults below and a ClassVar norm as errors.
class EventBisection(optx.AbstractRootFinder):  # type: ignore[misc]
    """Bisection of ``[options["lower"], options["upper"]]``, on which the
    function falls from positive to negative, until the bracket is at most
    ``atol + rtol |t|`` wide (it terminates on the bracket alone: the function's
    value at the root is as small as the floating-point state allows).

    Attributes:
        rtol: relative width of the final bracket (default two units in the last
            place of a float64).
        atol: absolute width of the final bracket (s).
    """

    rtol: float = 4.5e-16
    atol: float = 1e-16
    norm: ClassVar[Callable[[PyTree], FloatScalar]] = jnp.abs  # type: ignore[misc]

    def init(self, fn, y, args, options, f_struct, aux_struct, tags) -> _State:
        del fn, y, args, aux_struct, tags
        return _State(
            lower=jnp.asarray(options["lower"], f_struct.dtype),
            upper=jnp.asarray(options["upper"], f_struct.dtype),
            error=jnp.array(jnp.inf, f_struct.dtype),
        )

    def step(self, fn, y, args, options, state: _State, tags):
        del options, tags
        error, aux = fn(y, args)
        above = error >= 0  # the root lies after y
        lower = jnp.where(above, y, state.lower)
        upper = jnp.where(above, state.upper, y)
        return lower + 0.5 * (upper - lower), _State(lower, upper, error), aux

    def terminate(
        self, fn, y, args, options, state: _State, tags
    ) -> tuple[Bool[Array, ""], optx.RESULTS]:
        del fn, args, options, tags
        narrow = jnp.abs(state.upper - state.lower) <= self.atol + self.rtol * jnp.abs(
            y
        )
        # (mypy reads an eqx.Enumeration's items as strings.)
        return narrow, optx.RESULTS.successful  # type: ignore[return-value]

    def postprocess(self, fn, y, aux, args, options, state, tags, result) -> Any:
        del fn, args, options, state, tags, result
        return y, aux, {}
