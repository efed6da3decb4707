"""Checks of the public functions' arguments, with the command line's ranges: a
Python call is refused where the same value on the command line is (exit 2)."""

from __future__ import annotations

import math
import numbers

from deployjax.internal import require_case

__all__ = ["check_integer", "check_positive", "require_case"]


def check_integer(name: str, value: object, low: int, high: int) -> int:
    """``value`` as an int in [low, high], else a `TypeError` or `ValueError`
    naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name}: expected an integer, got {type(value).__name__}")
    if not low <= int(value) <= high:
        raise ValueError(f"{name}: must be in [{low}, {high}], got {value!r}")
    return int(value)


def check_positive(name: str, value: object) -> float:
    """``value`` as a finite float > 0, else a `TypeError` or `ValueError` naming
    ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name}: expected a number, got {type(value).__name__}")
    if not (math.isfinite(float(value)) and float(value) > 0.0):
        raise ValueError(f"{name}: must be a finite number > 0, got {value!r}")
    return float(value)
