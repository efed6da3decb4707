"""Dispersions: probability distributions of case parameters, for Monte-Carlo runs.

Each dispersion names a numeric parameter by its path and draws it from a uniform
number u in (0, 1) by the inverse of its cumulative distribution function, so that a
draw is a smooth function of u and of the distribution's settings (the settings are
array leaves: changing them does not recompile, and they can be differentiated).

**Physical ranges.** Every draw is confined to the parameter's physical range (the
case file's rule, e.g. > 0 for a mass) by *truncation*: the distribution is
conditioned on the range, by drawing u inside the range's probability interval
[F(low), F(high)]. No draw outside the range ever reaches the simulation, and no
sample is rejected, so sample i's value depends on (seed, i) only.
"""

from __future__ import annotations

import abc
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
from jax.scipy.special import log_ndtr, ndtr, ndtri

from .._types import FloatScalar, FloatScalarLike
from .leaf import as_leaf

__all__ = [
    "DISPERSIONS",
    "AbstractDispersion",
    "LognormalDispersion",
    "NormalDispersion",
    "TruncatedNormalDispersion",
    "UniformDispersion",
]

#: u is kept this far inside (0, 1), so that an open bound is never reached.
_U_MARGIN = 1e-15


#: An infinite standardised bound is replaced by -+_FAR (its log CDF, about
#: -5e5, is finite: no NaN in derivatives, and no finite bound is that far).
_FAR = 1e3


def _standardised(bound, mean, std, infinite):
    """(bound - mean) / std, with an infinite bound replaced by -+_FAR *before* the
    division (a double where: its derivative is 0, not NaN)."""
    finite = jnp.isfinite(bound)
    value = (jnp.where(finite, bound, mean) - mean) / std
    return jnp.where(finite, value, infinite)


#: Below this log probability the normal quantile is found by Newton's method on
#: ``log_ndtr`` (``exp`` of it would underflow float64 near 1e-308).
_DEEP_LOG_P = -600.0


def _ndtri_of_log(log_p):
    """The standard normal quantile z with log Phi(z) = log_p (log_p <= 0), also
    far in the lower tail where Phi(z) underflows: there, from the asymptotic
    expansion Phi(z) ~ phi(z) / -z, refined by Newton steps on log_ndtr (quadratic
    convergence; four reach float64 precision from that start)."""
    deep = log_p < _DEEP_LOG_P
    moderate = ndtri(jnp.exp(jnp.where(deep, -1.0, log_p)))
    t = -2.0 * jnp.where(deep, log_p, 2 * _DEEP_LOG_P)  # > 0
    z = -jnp.sqrt(t - jnp.log(t) - jnp.log(2 * jnp.pi))
    for _ in range(4):
        log_pdf = -0.5 * z * z - 0.5 * jnp.log(2 * jnp.pi)
        log_cdf = log_ndtr(z)
        z = z - (log_cdf - jnp.where(deep, log_p, 2 * _DEEP_LOG_P)) * jnp.exp(
            log_cdf - log_pdf
        )
    return jnp.where(deep, z, moderate)


def _truncated_standard_normal(u, a, b):
    """Inverse CDF of the standard normal conditioned on [a, b] (a < b), accurate
    also far in a tail (e.g. [60, 160], where Phi is 1 in float64) and in the upper
    tail of a wide interval. A draw whose probability Phi(a) + u (Phi(b) - Phi(a))
    is above 1/2 is made in the reflected problem, -z on [-b, -a] with u -> 1 - u
    (the same value, by the symmetry of the normal), so every quantile is taken in
    a lower tail, where the probabilities are carried as logarithms:
    log(Phi(a) + u (Phi(b) - Phi(a))) = log Phi(b) + log(u + (1 - u) Phi(a)/Phi(b)).
    """
    flip = ndtr(a) + u * (ndtr(b) - ndtr(a)) > 0.5  # a decision: needs no precision
    low, high = jnp.where(flip, -b, a), jnp.where(flip, -a, b)
    v, one_minus_v = jnp.where(flip, 1.0 - u, u), jnp.where(flip, u, 1.0 - u)
    log_low, log_high = log_ndtr(low), log_ndtr(high)
    log_p = log_high + jnp.log(v + one_minus_v * jnp.exp(log_low - log_high))
    z = jnp.clip(_ndtri_of_log(jnp.minimum(log_p, 0.0)), low, high)
    return jnp.where(flip, -z, z)


def _truncated_normal(u, mean, std, low, high):
    """Inverse CDF of N(mean, std^2) conditioned on [low, high] (either infinite)."""
    u = jnp.clip(u, _U_MARGIN, 1.0 - _U_MARGIN)
    z = _truncated_standard_normal(
        u,
        _standardised(low, mean, std, -_FAR),
        _standardised(high, mean, std, _FAR),
    )
    return jnp.clip(mean + std * z, low, high)


class AbstractDispersion(eqx.Module):
    """A distribution of one case parameter about its nominal (case-file) value.

    Attributes:
        parameter: the parameter's path, e.g. ``"mortar.ejection_velocity"``
            (static).
    """

    #: The ``distribution`` key in a case file.
    distribution: ClassVar[str]
    parameter: eqx.AbstractVar[str]

    @abc.abstractmethod
    def draw(
        self,
        u: FloatScalarLike,
        nominal: FloatScalarLike,
        low: FloatScalarLike,
        high: FloatScalarLike,
    ) -> FloatScalar:
        """The value drawn for the uniform number ``u`` in (0, 1), given the
        parameter's nominal value and its physical range [low, high] (either may be
        infinite; draws are truncated to it)."""


class NormalDispersion(AbstractDispersion):
    """Normal about the nominal value: N(nominal, std^2), truncated to the physical
    range. (A case file may give ``relative_std``; it is stored as ``std``.)

    Attributes:
        std: standard deviation (parameter units), > 0.
    """

    distribution: ClassVar[str] = "normal"
    parameter: str = eqx.field(static=True)
    std: FloatScalar = eqx.field(converter=as_leaf)

    def draw(self, u, nominal, low, high):
        return _truncated_normal(u, nominal, self.std, low, high)


class TruncatedNormalDispersion(AbstractDispersion):
    """N(nominal, std^2) conditioned on [low, high] (intersected with the physical
    range).

    Attributes:
        std: standard deviation (parameter units), > 0.
        low, high: the truncation bounds, low < high.
    """

    distribution: ClassVar[str] = "truncated_normal"
    parameter: str = eqx.field(static=True)
    std: FloatScalar = eqx.field(converter=as_leaf)
    low: FloatScalar = eqx.field(converter=as_leaf)
    high: FloatScalar = eqx.field(converter=as_leaf)

    def draw(self, u, nominal, low, high):
        return _truncated_normal(
            u,
            nominal,
            self.std,
            jnp.maximum(low, self.low),
            jnp.minimum(high, self.high),
        )


class UniformDispersion(AbstractDispersion):
    """Uniform on [low, high] (inside the physical range; checked on loading).

    Attributes:
        low, high: the bounds (parameter units), low < high.
    """

    distribution: ClassVar[str] = "uniform"
    parameter: str = eqx.field(static=True)
    low: FloatScalar = eqx.field(converter=as_leaf)
    high: FloatScalar = eqx.field(converter=as_leaf)

    def draw(self, u, nominal, low, high):
        u = jnp.clip(u, _U_MARGIN, 1.0 - _U_MARGIN)
        return jnp.clip(self.low + u * (self.high - self.low), low, high)


class LognormalDispersion(AbstractDispersion):
    """Lognormal with median at the nominal value and the given relative standard
    deviation: nominal * exp(s Z), s = sqrt(log(1 + relative_std^2)), Z standard
    normal (so the distribution's std / mean is ``relative_std``); truncated to the
    physical range. The nominal value must be > 0.

    Attributes:
        relative_std: std / mean of the distribution, > 0.
    """

    distribution: ClassVar[str] = "lognormal"
    parameter: str = eqx.field(static=True)
    relative_std: FloatScalar = eqx.field(converter=as_leaf)

    def draw(self, u, nominal, low, high):
        s = jnp.sqrt(jnp.log1p(self.relative_std**2))
        positive, finite = low > 0, jnp.isfinite(high)
        z_low = jnp.where(
            positive, jnp.log(jnp.where(positive, low, nominal) / nominal) / s, -jnp.inf
        )
        z_high = jnp.where(
            finite, jnp.log(jnp.where(finite, high, nominal) / nominal) / s, jnp.inf
        )
        z = _truncated_normal(u, 0.0, 1.0, z_low, z_high)
        return jnp.clip(nominal * jnp.exp(s * z), low, high)


#: ``distribution`` key -> class.
DISPERSIONS: dict[str, type[AbstractDispersion]] = {
    cls.distribution: cls
    for cls in (
        NormalDispersion,
        UniformDispersion,
        LognormalDispersion,
        TruncatedNormalDispersion,
    )
}
