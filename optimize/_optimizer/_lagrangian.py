"""The augmented Lagrangian of the scaled design problem."""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True, eq=False)
class AugmentedLagrangian:
    """The PHR augmented Lagrangian for inequalities g >= 0, of the objective
    divided by ``objective_scale``; its multipliers and penalty change between
    inner solves (`updated`, `grown`: new values)."""

    objective_scale: float
    multipliers: np.ndarray
    penalty: float

    def __call__(self, f, g, df, dg):
        """The augmented Lagrangian and its gradient in z."""
        multipliers, penalty = self.multipliers, self.penalty
        shifted = np.maximum(0.0, multipliers - penalty * g)
        value = f / self.objective_scale + np.sum(shifted**2 - multipliers**2) / (
            2 * penalty
        )
        return value, df / self.objective_scale - shifted @ dg

    def updated(self, g) -> AugmentedLagrangian:
        """The first-order multiplier update after an inner solve."""
        multipliers = np.maximum(0.0, self.multipliers - self.penalty * g)
        return dataclasses.replace(self, multipliers=multipliers)

    def grown(self) -> AugmentedLagrangian:
        """A ten times larger penalty (at most 1e8), when the violation stalls."""
        return dataclasses.replace(self, penalty=min(10.0 * self.penalty, 1e8))
