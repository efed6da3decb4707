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
from jax.scipy.special import ndtr, ndtri

from ._leaf import as_leaf
from ._types import FloatScalar, FloatScalarLike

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


def _inside(u, low_p, high_p):
    """u in (0, 1) mapped into the probability interval [low_p, high_p]."""
    u = jnp.clip(u, _U_MARGIN, 1.0 - _U_MARGIN)
    return low_p + u * (high_p - low_p)


#: A standardised bound beyond which the normal CDF is 0 or 1 in float64.
_FAR = 40.0


def _standardised(bound, mean, std, infinite):
    """(bound - mean) / std, with an infinite bound replaced by -+_FAR *before* the
    division (a double where: its derivative is 0, not NaN)."""
    finite = jnp.isfinite(bound)
    value = (jnp.where(finite, bound, mean) - mean) / std
    return jnp.where(finite, jnp.clip(value, -_FAR, _FAR), infinite)


def _truncated_normal(u, mean, std, low, high):
    """Inverse CDF of N(mean, std^2) conditioned on [low, high] (either infinite)."""
    low_p = ndtr(_standardised(low, mean, std, -_FAR))
    high_p = ndtr(_standardised(high, mean, std, _FAR))
    value = mean + std * ndtri(_inside(u, low_p, high_p))
    return jnp.clip(value, low, high)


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
