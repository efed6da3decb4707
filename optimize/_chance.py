"""A failure-probability requirement of a robust design, and the sizes of its
surrogate and of its verification."""

from __future__ import annotations

import dataclasses
import math

#: Most draws of the smoothed surrogate: every evaluation of the optimizer runs
#: them all, and an optimization takes hundreds of evaluations.
MAX_DRAWS = 2**20
#: Most samples of the verification run (one Monte-Carlo run of the design).
MAX_VERIFICATION_SAMPLES = 10**7

#: The 95 % normal quantile of the Wilson intervals (deployjax.wilson_interval).
_Z95 = 1.959963984540054


def confirmable_estimate(failure_probability: float, samples: int) -> float:
    """The Monte-Carlo estimate whose 95 % Wilson interval over ``samples`` samples
    ends exactly at ``failure_probability`` P: an estimate at or below it confirms
    P. The Wilson interval is the set of p with (estimate - p)^2 <= z^2 p (1 - p) /
    n, so its upper end is P where estimate = P - z sqrt(P (1 - P) / n). Not
    positive: no estimate (not even 0 failures) can confirm P with so few samples."""
    p = failure_probability
    return p - _Z95 * math.sqrt(p * (1.0 - p) / samples)


@dataclasses.dataclass(frozen=True)
class ChanceConstraint:
    """A failure-probability requirement for
    [`optimize.optimize_design`][optimize.optimize_design].

    Attributes:
        failure_probability: the largest allowed probability (0 < P < 1) that a
            deployment fails (slack lines, stall or lateness, and a snatch load
            above ``constraints.max_snatch_load`` when the case sets it: the ``any``
            mode of [`deployjax.monte_carlo`][deployjax.monte_carlo] and of
            [`deployjax.failure_sensitivity`][deployjax.failure_sensitivity]) under
            the case's ``[[dispersions]]``.
        draws: the fixed batch of draws (common random numbers: samples 0 .. draws - 1
            of ``seed``) over which the smoothed failure probability
            ([`deployjax.failure_sensitivity`][deployjax.failure_sensitivity]) is the
            optimizer's constraint (default ``max(512, ceil(10 / P))``: about ten
            failures expected at P). An evaluation's cost is proportional to the draws
            (forward mode, one tangent per design variable; see docs/performance-history.md).
        seed: the seed of those draws.
        verification_samples: the size of the independent Monte-Carlo run that
            verifies the design (default: ``ceil(200 / P)`` rounded up to a multiple
            of 1024, at least 4096: about 200 failures expected at P).
        verification_seed: its seed (default ``seed + 1``: draws independent of the
            optimizer's).
        smoothing: widths of the smoothed indicators (default
            [`deployjax.SMOOTHING`][deployjax.SMOOTHING]).
        chunk_size: draws per compiled batch of the surrogate. With more than two
            chunks of draws the optimizer first converges on one eighth of them (at
            least one chunk: a subset of the same draws), then on all.
    """

    failure_probability: float
    draws: int | None = None
    seed: int = 0
    verification_samples: int | None = None
    verification_seed: int | None = None
    smoothing: dict[str, float] | None = None
    chunk_size: int = 128

    def __post_init__(self):
        p = self.failure_probability
        if not (isinstance(p, int | float) and 0.0 < p < 1.0):
            raise ValueError(f"failure_probability must be in (0, 1), got {p!r}")
        if self.draws is not None and self.draws < 1:
            raise ValueError(f"draws must be >= 1, got {self.draws}")
        if self.verification_samples is not None and self.verification_samples < 1:
            raise ValueError(
                f"verification_samples must be >= 1, got {self.verification_samples}"
            )
        # Work sized by P: refuse what cannot finish (the defaults grow as 1/P).
        if self.surrogate_draws > MAX_DRAWS:
            raise ValueError(
                f"draws: {self.surrogate_draws} surrogate draws (10/P for P = {p:g}) "
                f"are more than {MAX_DRAWS} (every evaluation runs them all); "
                "ask for a larger failure probability or fewer draws"
            )
        if confirmable_estimate(p, self.samples_to_verify) <= 0.0:
            needed = math.floor(_Z95**2 * (1.0 - p) / p) + 1
            raise ValueError(
                f"verification_samples: {self.samples_to_verify} samples cannot "
                f"confirm P = {p:g} (even with no failure their 95 % interval reaches "
                f"above P); at least {needed} are needed"
            )
        if self.samples_to_verify > MAX_VERIFICATION_SAMPLES:
            raise ValueError(
                f"verification_samples: {self.samples_to_verify} samples (200/P for "
                f"P = {p:g}) are more than {MAX_VERIFICATION_SAMPLES}; ask for a "
                "larger failure probability or fewer samples"
            )

    @property
    def surrogate_draws(self) -> int:
        if self.draws is not None:
            return int(self.draws)
        return max(512, math.ceil(10.0 / self.failure_probability))

    @property
    def samples_to_verify(self) -> int:
        if self.verification_samples is not None:
            return int(self.verification_samples)
        return max(4096, -(-math.ceil(200.0 / self.failure_probability) // 1024) * 1024)

    @property
    def seed_to_verify(self) -> int:
        return (
            self.seed + 1 if self.verification_seed is None else self.verification_seed
        )
