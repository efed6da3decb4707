"""Gradients through the simulation against central finite differences, for every
parameter deployjax reports a derivative for (each system, and the mortar descending
through the U.S. 1976 atmosphere), across
section jumps and rocket burnout."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from deployjax import (
    canonical_case,
    case_from_dict,
    case_to_dict,
    default_case,
    get_parameter,
    parameter_paths,
    set_parameter,
    simulate,
    simulate_case,
    status_code,
)
from deployjax.internal import DIFFERENTIABLE_OUTPUTS, result_jacobian

OUTPUTS = DIFFERENTIABLE_OUTPUTS

#: Paths whose derivatives deployjax does not report (settings and requirements the
#: run does not read).
NOT_REPORTED = ("constraints.", "optimize.", "simulation.rtol", "simulation.atol")


def _reported_paths(case, system):
    return [
        p
        for p in parameter_paths(case.with_system(system))
        if not p.startswith(NOT_REPORTED)
    ]


def _descending_us1976(d):
    """The default case 45 degrees below the horizon in the U.S. Standard
    Atmosphere 1976: density and pressure change with altitude along the run."""
    d["atmosphere"] = {"model": "us1976"}
    d["flight"]["flight_path_angle"] = -45.0
    return d


_DEFAULT = default_case()
#: Every path deployjax reports a derivative for, for each system (the default rocket
#: burns out at 0.5 s, mid-way through the lines: its impulse and thrust move
#: burnout), and the mortar descending through the U.S. 1976 atmosphere.
PARAMETERS = {
    system: _reported_paths(_DEFAULT, system)
    for system in ("mortar", "drogue", "rocket")
}
PARAMETERS["mortar-us1976"] = _reported_paths(
    case_from_dict(_descending_us1976(case_to_dict(_DEFAULT))), "mortar"
)


def _values(case):
    result = simulate(case, save_series=False)
    return {name: float(getattr(result, name)) for name in OUTPUTS}


def _outputs(case):
    result = simulate_case(case, save_series=False)
    return {name: getattr(result, name) for name in OUTPUTS}


def _jacobian(case):
    """The forward-mode Jacobian deployjax reports, by output and path."""
    return result_jacobian(case)[1]


def _tight(default_dict, system):
    # Tolerances are array leaves: tightening them reuses the compiled Jacobian.
    default_dict["simulation"].update(rtol=1e-11, atol=1e-11)
    default_dict["mortar"]["ejection_velocity"] = 45.0  # tension stays positive
    return canonical_case(case_from_dict(default_dict, system=system))


@pytest.fixture(scope="module")
def cases():
    import tomllib

    from conftest import DEFAULT_CASE

    out = {}
    for name in PARAMETERS:
        d = tomllib.loads(DEFAULT_CASE.read_text())
        if name.endswith("-us1976"):
            d = _descending_us1976(d)
        case = _tight(d, name.split("-")[0])
        out[name] = (case, _jacobian(case), _values(case))
    return out


@pytest.mark.parametrize(
    "system,path", [(s, p) for s, paths in PARAMETERS.items() for p in paths]
)
def test_gradient_matches_central_difference(cases, system, path):
    case, jacobian, values = cases[system]
    value = float(get_parameter(case, path))
    size = abs(value) or 1.0  # a parameter at 0 (a flight-path angle, a rate)
    step = 1e-5 * size
    plus = _values(canonical_case(set_parameter(case, path, value + step)))
    minus = _values(canonical_case(set_parameter(case, path, value - step)))
    for name in OUTPUTS:
        ad = jacobian[name][path]
        fd = (float(plus[name]) - float(minus[name])) / (2 * step)
        scale = max(abs(fd), 1e-6 * abs(float(values[name])) / size, 1e-9)
        assert np.isfinite(ad)
        assert abs(ad - fd) <= 1e-4 * scale, (name, ad, fd)


def test_gradients_finite_under_vmap_with_stall_and_time_limit(cases):
    # Reverse mode under vmap (robust design's surrogate) over a batch that mixes a
    # stall, the time limit and full stretch: one backward pass of a weighted sum
    # of every output, against the unbatched forward-mode Jacobian.
    case, _, _ = cases["drogue"]
    drag_areas = jnp.array([0.05, 0.5, 2.0, 6.0])  # stall, ..., full stretch
    limits = jnp.array([20.0, 20.0, 2.0, 20.0])  # the third hits the time limit
    weights = {"deployment_time": 1.0, "rate_at_end": 0.3, "min_tension": 1e-3}
    weights |= {"deployed_length": 0.7, "vehicle_velocity_at_end": 0.1}

    def build(area, limit):
        c = eqx.tree_at(lambda c: c.drogue.drag_area, case, area)
        return eqx.tree_at(lambda c: c.simulation.time_limit, c, limit)

    def weighted(c):
        outputs = _outputs(c)
        return sum(w * outputs[name] for name, w in weights.items())

    batch = jax.vmap(build)(drag_areas, limits)
    grad = eqx.filter_jit(jax.vmap(jax.grad(weighted)))(batch)
    values = eqx.filter_jit(jax.vmap(lambda c: simulate_case(c, save_series=False)))(
        batch
    )
    assert set(np.asarray(status_code(values.status)).tolist()) == {0, 1, 2}
    for leaf in jax.tree.leaves(grad):
        assert np.all(np.isfinite(np.asarray(leaf)))
    # Each element's gradient equals the unbatched derivative.
    for i in range(len(drag_areas)):
        single = _jacobian(canonical_case(build(drag_areas[i], limits[i])))
        for path in ("drogue.drag_area", "vehicle.mass", "simulation.time_limit"):
            expected = sum(w * single[name][path] for name, w in weights.items())
            np.testing.assert_allclose(
                get_parameter(grad, path)[i], expected, rtol=1e-9, atol=1e-12
            )


def test_stall_time_gradient(cases):
    # A stall's time is located by root finding, so it is differentiable too.
    case, _, _ = cases["mortar"]
    case = canonical_case(set_parameter(case, "mortar.ejection_velocity", 9.0))
    jac = _jacobian(case)
    step = 1e-5 * 9.0
    plus = _values(
        canonical_case(set_parameter(case, "mortar.ejection_velocity", 9.0 + step))
    )
    minus = _values(
        canonical_case(set_parameter(case, "mortar.ejection_velocity", 9.0 - step))
    )
    for name in ("deployment_time", "deployed_length"):
        fd = (float(plus[name]) - float(minus[name])) / (2 * step)
        ad = jac[name]["mortar.ejection_velocity"]
        assert abs(ad - fd) <= 1e-4 * abs(fd), (name, ad, fd)
