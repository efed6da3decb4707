"""Bracketing root finding on the host: the Illinois variant of regula falsi."""

import math
from collections.abc import Callable


def illinois(
    function: Callable[[float], float],
    low: float,
    high: float,
    f_low: float,
    f_high: float,
    *,
    xtol: float,
    ftol: float = -math.inf,
    iterations: int = 200,
) -> tuple[float, float]:
    """Shrink a bracket ``[low, high]`` of a sign change, ``function(low) = f_low <
    0 <= f_high = function(high)``, by the Illinois variant of regula falsi:
    bracketing like bisection, superlinear like the secant method (the end that
    stays put twice in a row has its value halved). A regula-falsi point that is not
    strictly inside the bracket is replaced by the midpoint.

    Stops when the bracket is ``xtol`` wide at most, when ``f_high <= ftol`` after
    an evaluation, or after ``iterations`` evaluations. Returns the final bracket:
    its infeasible (negative) and its feasible end.
    """
    side = 0
    for _ in range(iterations):
        if high - low <= xtol:
            break
        middle = (low * f_high - high * f_low) / (f_high - f_low)
        if not low < middle < high:
            middle = 0.5 * (low + high)
        f_middle = function(middle)
        if f_middle < 0:
            low, f_low = middle, f_middle
            if side == -1:
                f_high *= 0.5
            side = -1
        else:
            high, f_high = middle, f_middle
            if side == 1:
                f_low *= 0.5
            side = 1
        if f_high <= ftol:
            break
    return low, high
