"""Monte-Carlo draws: each dispersion sampled by JAX's random numbers, kept inside the physical range of its parameter, block by block so that a sample's values do not depend on the chunk size."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._casefile.validate import physical_range
from .._engine.simulate import canonical_case
from .._model.case import Case
from .._model.paths import get_parameter
from .._runtime.store import stored_jit


def _physical_bounds(case: Case) -> tuple[np.ndarray, np.ndarray]:
    """Each dispersed parameter's physical range (closed; open ends nudged inward)."""
    model = type(case.atmosphere).model
    lows, highs = [], []
    for d in case.dispersions:
        low, high = physical_range(d.parameter, model).closed()
        lows.append(low)
        highs.append(high)
    return np.array(lows), np.array(highs)


def _draw(index, key, case, dispersions, lows, highs):
    sample_key = jax.random.fold_in(key, index)
    values = []
    for j, dispersion in enumerate(dispersions):
        u = jax.random.uniform(jax.random.fold_in(sample_key, j), dtype=float)
        nominal = get_parameter(case, dispersion.parameter)
        values.append(dispersion.draw(u, nominal, lows[j], highs[j]))
    return jnp.stack(values)


@stored_jit(name="deployjax.draw_batch", label="the draws of the samples")
def _draw_batch(indices, key_data, case, dispersions, lows, highs):
    key = jax.random.wrap_key_data(key_data)
    return jax.vmap(lambda i: _draw(i, key, case, dispersions, lows, highs))(indices)


#: Samples per call of the compiled draws (`draw_samples`): one program per case
#: structure, whatever the number of samples asked for.
_DRAW_BLOCK = 1024


def draw_samples(case: Case, indices, seed: int = 0) -> dict[str, np.ndarray]:
    """The dispersed parameter values of the given sample indices, by path (what
    [`monte_carlo`][deployjax.monte_carlo] simulates for those samples). One
    compiled block of draws per case structure serves any number of indices."""
    if not case.dispersions:
        raise ValueError("the case has no [[dispersions]]")
    lows, highs = _physical_bounds(case)
    indices = np.asarray(indices)
    key_data = jax.random.key_data(jax.random.key(seed))
    base = canonical_case(case.without_study_settings())
    blocks = [np.empty((0, len(case.dispersions)))]
    for first in range(0, len(indices), _DRAW_BLOCK):
        block = indices[first : first + _DRAW_BLOCK]
        # Padded with its last index to the block's size (each draw depends on its
        # own index only).
        padded = np.pad(block, (0, _DRAW_BLOCK - len(block)), mode="edge")
        values = _draw_batch(
            jnp.asarray(padded), key_data, base, case.dispersions, lows, highs
        )
        blocks.append(np.asarray(values)[: len(block)])
    values = np.concatenate(blocks)
    return {d.parameter: values[:, j] for j, d in enumerate(case.dispersions)}
