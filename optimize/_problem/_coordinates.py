"""Normalised design coordinates: each design variable mapped to z in [0, 1],
linearly between its bounds, or logarithmically between positive bounds."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from deployjax import DesignVariable


def design_values(z, lows, highs, log, xp=jnp):
    """Design values from normalised coordinates z in [0, 1]: linear between the
    bounds, in log space where ``log`` (positive bounds). ``xp`` is ``jax.numpy``
    inside the compiled evaluator and ``numpy`` on the host."""
    log = xp.asarray(log)
    low, high = (xp.where(log, xp.log(xp.where(log, x, 1.0)), x) for x in (lows, highs))
    scaled = low + z * (high - low)
    # exp only where log: a linear value's exp may overflow (and NaN its gradient).
    return xp.where(log, xp.exp(xp.where(log, scaled, 0.0)), scaled)


def design_coordinates(values, lows, highs, log):
    """Inverse of `design_values` (NumPy), clipped to [0, 1]."""
    log = np.asarray(log)
    values = np.clip(values, lows, highs)
    low, high, scaled = (
        np.where(log, np.log(np.where(log, x, 1.0)), x) for x in (lows, highs, values)
    )
    return np.clip((scaled - low) / (high - low), 0.0, 1.0)


@dataclasses.dataclass(frozen=True, eq=False)
class DesignSpace:
    """The design variables' parameter paths and bounds, and the map between their
    values and the normalised coordinates z (host side).

    Attributes:
        paths: the design variables' parameter paths, in order.
        lows, highs: their bounds.
        log: whether each is mapped logarithmically (a positive lower bound).
    """

    paths: tuple[str, ...]
    lows: np.ndarray
    highs: np.ndarray
    log: tuple[bool, ...]

    @classmethod
    def of(cls, variables: tuple[DesignVariable, ...]) -> DesignSpace:
        lows = np.array([float(v.low) for v in variables])
        return cls(
            paths=tuple(v.parameter for v in variables),
            lows=lows,
            highs=np.array([float(v.high) for v in variables]),
            log=tuple(bool(low > 0) for low in lows),
        )

    def values(self, z) -> np.ndarray:
        """The design values at z."""
        return np.asarray(
            design_values(np.asarray(z), self.lows, self.highs, self.log, xp=np)
        )

    def coordinates(self, values) -> np.ndarray:
        """The coordinates z of design values (clipped into the bounds)."""
        return design_coordinates(
            np.asarray(values, float), self.lows, self.highs, np.array(self.log)
        )

    def spans(self, values: np.ndarray) -> np.ndarray:
        """d value / dz at ``values``: (high - low), or value * ln(high / low)."""
        log = np.array(self.log)
        return np.where(
            log,
            values * np.log(np.where(log, self.highs / self.lows, 1.0)),
            self.highs - self.lows,
        )
