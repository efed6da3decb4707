"""Values of a run at requested sample times, by the solver's own interpolation of its saved points."""

from typing import TYPE_CHECKING

import jax.numpy as jnp
import numpy as np

from .hermite import hermite

if TYPE_CHECKING:
    pass


def _hermite_fill(t, values, slopes, points_per_step):
    """Cubic Hermite interpolation of ``values`` (points x columns) between the
    points ``t``, ``points_per_step`` sub-points per interval (NumPy)."""
    s = np.linspace(0.0, 1.0, points_per_step, endpoint=False)[None, :, None]
    h = np.diff(t)[:, None, None]
    v0, v1 = values[:-1, None, :], values[1:, None, :]
    d0, d1 = slopes[:-1, None, :] * h, slopes[1:, None, :] * h
    filled = hermite(s, v0, d0, v1, d1)
    times = t[:-1, None] + s[..., 0] * h[..., 0]
    return (
        np.concatenate([times.reshape(-1), t[-1:]]),
        np.concatenate([filled.reshape(-1, values.shape[1]), values[-1:]]),
    )


def _interpolate(query, times, values, slopes, valid):
    """Cubic Hermite interpolation of ``values`` (points x 4) at the times ``query``
    from samples at sorted ``times`` with derivatives ``slopes``; returns which query
    times fall inside the valid points' span, and the values there (fourth-order
    accurate in the step size). Masked arithmetic uses safe values first, so that
    gradients stay finite."""
    n = times.shape[0]
    index = jnp.clip(jnp.searchsorted(times, query, side="right") - 1, 0, n - 2)
    t0, t1 = times[index], times[index + 1]
    pair = valid[index] & valid[index + 1]
    last = valid[index] & ~valid[index + 1] & (query == t0)  # exactly the last point
    span = pair & (t1 > t0) & (query >= t0) & (query <= t1)
    step = jnp.where(span, t1 - t0, 1.0)
    s = jnp.where(span, (query - jnp.where(span, t0, 0.0)) / step, 0.0)[:, None]
    y0 = jnp.where(span[:, None] | last[:, None], values[index], 0.0)
    y1 = jnp.where(span[:, None], values[index + 1], 0.0)
    d0 = jnp.where(span[:, None], slopes[index], 0.0) * step[:, None]
    d1 = jnp.where(span[:, None], slopes[index + 1], 0.0) * step[:, None]
    interpolated = hermite(s, y0, d0, y1, d1)
    return span | last, jnp.where(last[:, None], y0, interpolated)
