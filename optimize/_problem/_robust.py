"""Robust (chance-constrained) design: the failure probability under the case's
``[[dispersions]]`` as a constraint of the design problem."""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from typing import final

import jax
import jax.numpy as jnp
import numpy as np

from deployjax import (
    SMOOTHING,
    Case,
    DesignVariable,
    canonical_case,
    failure_modes,
    failure_sensitivity,
    monte_carlo,
    set_parameters,
    simulate,
    status_code,
    status_name,
    stored_jit,
)

from .._chance import ChanceConstraint
from .._constraints import reaction_load_margin
from .._objective import objective
from ._base import AbstractProblem, LastCall, nominal_summary
from ._coordinates import DesignSpace, design_values

#: The margins of the robust problem, in the order they are reported.
ROBUST_CONSTRAINTS: tuple[str, ...] = ("failure_probability", "reaction_load")

#: Most re-optimizations with a tightened surrogate target after a verification
#: that does not confirm the requirement.
MAX_CORRECTIONS = 3

#: Floor of the smoothed probability under the logarithm.
_TINY = 1e-300


@stored_jit(name="optimize.closed_form", label="the robust problem's closed form")
def _closed_form(z, case, lows, highs, paths, log):
    """Objective, reaction-load margin, their gradients in z and d values / dz (no
    simulation: eq. (9) and the weight relations are closed form)."""

    def outputs(z):
        values = design_values(z, lows, highs, log)
        designed = set_parameters(case, {p: values[i] for i, p in enumerate(paths)})
        margin = reaction_load_margin(designed)
        return jnp.stack([objective(designed), margin]), values

    out, _ = outputs(z)
    jacobian, dvalues = jax.jacfwd(outputs)(z)
    return out, jacobian, jnp.diagonal(dvalues)


@final
class RobustProblem(AbstractProblem):
    """The chance-constrained problem: margins ``failure_probability``, ln(target /
    smoothed failure probability over the fixed draws) (logarithmic: the
    probability falls by orders of magnitude over a few per cent of a design
    variable, and the logarithm keeps the constraint well scaled), and
    ``reaction_load`` (at the nominal design, eq. (9), N). The failure is the
    ``any`` mode of [`deployjax.failure_modes(case)`][deployjax.failure_modes]: with
    ``constraints.max_snatch_load`` it includes a snatch load above that limit
    (there is then no separate ``snatch_load`` margin: the limit is part of the
    chance constraint).

    Attributes:
        chance: the requirement.
        target: the surrogate's target (P, or lower after corrections:
            `with_surrogate`).
        draws: the draws the surrogate uses (all, or those of the coarse phase).
        coarse_draws: the draws of the first, coarse phase.
        verification_callback: called with (samples done, samples) during each
            verification run.
    """

    def __init__(
        self,
        case: Case,
        variables: tuple[DesignVariable, ...],
        chance: ChanceConstraint,
        verification_callback: Callable[[int, int], None] | None = None,
    ):
        if not case.dispersions:
            raise ValueError(
                "a failure-probability requirement needs [[dispersions]] in the case"
            )
        self.original = case
        self.case = canonical_case(case.without_study_settings())
        self.space = DesignSpace.of(variables)
        self.constraints = ROBUST_CONSTRAINTS
        self.scales = np.array([1.0, float(case.constraints.max_reaction_load)])
        self.chance = chance
        self.target = chance.failure_probability
        self.dispersed = canonical_case(case)  # keeps the dispersions
        self.smoothing = {**SMOOTHING, **(chance.smoothing or {})}
        #: The failure modes the chance constraint counts under ``any``: ``snatch``
        #: too when the case sets ``constraints.max_snatch_load``, ``opening``
        #: when it sets ``constraints.max_opening_load``.
        self.modes = failure_modes(case)
        for mode in ("snatch", "opening"):
            if mode not in self.modes:  # its width would mean nothing
                self.smoothing.pop(mode, None)
        self.draws = chance.surrogate_draws
        chunk = min(chance.chunk_size, self.draws)
        self.chunk_size = chunk
        coarse = max(chunk, -(-(self.draws // 8) // chunk) * chunk)
        self.coarse_draws = coarse if self.draws > 2 * chunk else self.draws
        self.verification_callback = verification_callback
        self._surrogate: LastCall[tuple[float, np.ndarray]] = LastCall()

    def with_surrogate(
        self, *, draws: int | None = None, target: float | None = None
    ) -> RobustProblem:
        """This problem with the surrogate over the first ``draws`` of the fixed
        draws, or aiming at ``target``: a new problem that shares this one's memo
        (keyed by the draws too)."""
        changed = copy.copy(self)
        changed.draws = self.draws if draws is None else draws
        changed.target = self.target if target is None else target
        return changed

    def surrogate(self, z) -> tuple[float, np.ndarray]:
        """The smoothed failure probability over the fixed draws at z, and its
        gradient with respect to the design values (remembered)."""

        def smoothed():
            designed = set_parameters(self.dispersed, self.design(z))
            result = failure_sensitivity(
                designed,
                self.paths,
                self.draws,
                seed=self.chance.seed,
                chunk_size=self.chunk_size,
                smoothing=self.smoothing,
                modes=("any",),
            )
            gradient = np.array([result["gradient"]["any"][p] for p in self.paths])
            return result["smoothed"]["any"], gradient

        return self._surrogate((np.asarray(z, float).tobytes(), self.draws), smoothed)

    def _margin(self, probability: float) -> float:
        """The ``failure_probability`` margin of a smoothed probability."""
        return math.log(self.target / max(probability, _TINY))

    def evaluate(self, z):
        space = self.space
        out, jacobian, dvalues = _closed_form(
            jnp.asarray(z, float),
            self.case,
            space.lows,
            space.highs,
            self.paths,
            space.log,
        )
        out, jacobian, dvalues = map(np.asarray, (out, jacobian, dvalues))
        probability, gradient = self.surrogate(z)
        probability = max(probability, _TINY)
        margins = np.array([self._margin(probability), out[1]])
        jacobian_margins = np.stack([-gradient * dvalues / probability, jacobian[1]])
        status = status_name(simulate(self.designed_case(z), save_series=False).status)
        return out[0], margins, jacobian[0], jacobian_margins, status

    def nominal(self, z) -> dict:
        """The nominal run at z, by the plain jitted simulation (its snatch load
        too, with a ``[snatch]`` table, and its opening load with an
        ``[inflation]`` table)."""
        result = simulate(self.designed_case(z), save_series=False)
        return nominal_summary(
            status_code(result.status),
            result.min_tension,
            result.deployment_time,
            result.snatch_load,
            result.opening_load,
        )

    def verify(self, z) -> dict[str, float]:
        probability, _ = self.surrogate(z)
        case = self.designed_case(z)
        return {
            "failure_probability": self._margin(probability),
            "reaction_load": float(reaction_load_margin(case)),
        }

    def verify_by_monte_carlo(self, z, round_: int = 0) -> dict:
        """An independent Monte-Carlo run at z (seed ``seed_to_verify + round_``):
        the estimate, its Wilson interval and the verdict against the requirement
        (``confirmed``: the interval lies at or below P; ``not confirmed``: above;
        ``inconclusive``: it contains P)."""
        designed = set_parameters(self.dispersed, self.design(z))
        samples = self.chance.samples_to_verify
        seed = self.chance.seed_to_verify + round_
        run = monte_carlo(
            designed, samples, seed=seed, callback=self.verification_callback
        )
        probability = run.failure_probability()
        low, high = probability["any"]["ci95"]
        required = self.chance.failure_probability
        verdict = (
            "confirmed"
            if high <= required
            else ("not confirmed" if low > required else "inconclusive")
        )
        return {
            "samples": samples,
            "seed": seed,
            "estimate": probability["any"]["estimate"],
            "ci95": [low, high],
            "modes": probability,
            "verdict": verdict,
        }
