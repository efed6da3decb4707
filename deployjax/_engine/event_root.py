"""The root finder that places a segment's end: the Illinois method on the last
step's bracket.

A segment ends at the first of two events, the section's end (x = end) and a stall
(rate = 0), located as the root of one condition, ``min(end - x, rate)``, which
falls through zero at whichever comes first (`deployjax.simulate_case`). One
scalar condition keeps the root finding and its implicit derivative scalar (no LAPACK
call, so the compiled program can be stored, `deployjax._runtime.store`), but it has a
kink where the two are equal: Newton's method fails when both approach zero together
(a stall just short of a section's end). A bracketing method cannot fail there. Until
2026-12-22 it was bisection to two units in the last place of the time, about 50
iterations per event over every lane of a batch; the Illinois method needs a few
where the condition is smooth, and gives the same results to 1e-10 relative
(docs/performance-history.md). The event time's derivative comes from the implicit
function theorem (optimistix), whatever root finder located it.
"""

from collections.abc import Callable
from typing import Any, ClassVar

import equinox as eqx
import jax.numpy as jnp
import optimistix as optx
from jaxtyping import PyTree

from .._types import Array, Bool, FloatScalar

__all__ = ["EventIllinois"]


class _IllinoisState(eqx.Module):
    lower: FloatScalar
    upper: FloatScalar
    f_lower: FloatScalar
    f_upper: FloatScalar
    #: +1: the upper end was kept by the last step, -1: the lower, 0: neither yet.
    kept: Array
    #: |f| at the last evaluated point, and the tolerance on it.
    error: FloatScalar
    tolerance: FloatScalar


# mypy reads optimistix's eqx.AbstractVar fields (rtol, atol, norm) as dataclass fields
# without defaults, and so the defaults below and a ClassVar norm as errors.
class EventIllinois(optx.AbstractRootFinder):  # type: ignore[misc]
    """The Illinois method (regula falsi that halves the value kept at an end twice in
    a row) on ``[options["lower"], options["upper"]]``, on which the function falls
    from positive to negative; a step that lands outside the bracket bisects. It
    stops when the bracket is at most ``atol + rtol |t|`` wide or the function's
    value is at most ``ftol`` times its larger value at the bracket's ends (its
    change over the step): the event's time then errs by about ``ftol`` times the
    step. A bracket, so a kink of the condition (the module's docstring) cannot make
    it fail; superlinear where the condition is smooth.

    Attributes:
        rtol: relative width of a final bracket (default two units in the last place).
        atol: absolute width of a final bracket (s).
        ftol: the function's value that ends the search, relative to its values at
            the bracket's ends.
    """

    rtol: float = 4.5e-16
    atol: float = 1e-16
    ftol: float = 1e-14
    norm: ClassVar[Callable[[PyTree], FloatScalar]] = jnp.abs  # type: ignore[misc]

    def init(self, fn, y, args, options, f_struct, aux_struct, tags) -> _IllinoisState:
        del y, aux_struct, tags
        lower = jnp.asarray(options["lower"], f_struct.dtype)
        upper = jnp.asarray(options["upper"], f_struct.dtype)
        f_lower = jnp.maximum(fn(lower, args)[0], 0.0)
        f_upper = jnp.minimum(fn(upper, args)[0], 0.0)
        scale = jnp.maximum(jnp.abs(f_lower), jnp.abs(f_upper))
        return _IllinoisState(
            lower=lower,
            upper=upper,
            f_lower=f_lower,
            f_upper=f_upper,
            kept=jnp.array(0),
            error=jnp.array(jnp.inf, f_struct.dtype),
            tolerance=self.ftol * scale,
        )

    def step(self, fn, y, args, options, state: _IllinoisState, tags):
        del options, tags
        value, aux = fn(y, args)
        above = value >= 0  # the root lies after y
        lower = jnp.where(above, y, state.lower)
        upper = jnp.where(above, state.upper, y)
        f_lower = jnp.where(above, value, state.f_lower)
        f_upper = jnp.where(above, state.f_upper, value)
        kept = jnp.where(above, 1, -1)
        # Illinois: an end kept twice in a row has its value halved.
        f_upper = jnp.where(above & (state.kept == 1), 0.5 * f_upper, f_upper)
        f_lower = jnp.where(~above & (state.kept == -1), 0.5 * f_lower, f_lower)
        denominator = f_lower - f_upper
        safe = jnp.where(denominator > 0, denominator, 1.0)
        secant = lower + f_lower * (upper - lower) / safe
        inside = (denominator > 0) & (secant > lower) & (secant < upper)
        guess = jnp.where(inside, secant, lower + 0.5 * (upper - lower))
        error = jnp.abs(value)
        # Converged on the value: keep the point just evaluated.
        guess = jnp.where(error <= state.tolerance, y, guess)
        new = _IllinoisState(
            lower, upper, f_lower, f_upper, kept, error, state.tolerance
        )
        return guess, new, aux

    def terminate(
        self, fn, y, args, options, state: _IllinoisState, tags
    ) -> tuple[Bool[Array, ""], optx.RESULTS]:
        del fn, args, options, tags
        narrow = jnp.abs(state.upper - state.lower) <= self.atol + self.rtol * jnp.abs(
            y
        )
        done = narrow | (state.error <= state.tolerance)
        return done, optx.RESULTS.successful  # type: ignore[return-value]

    def postprocess(self, fn, y, aux, args, options, state, tags, result) -> Any:
        del fn, args, options, state, tags, result
        return y, aux, {}
