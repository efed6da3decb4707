"""Gradients through the simulation against central finite differences, for every
parameter deployjax reports a derivative for (each system, and the mortar descending
through the U.S. 1976 atmosphere), across section jumps, rocket burnout, the hold at
line stretch and its release, and the hold after full stretch; reverse mode under
vmap against forward mode."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import parameter_difference, without_inflation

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
    status_names,
)
from deployjax.internal import (
    DIFFERENTIABLE_OUTPUTS,
    ELASTIC_OUTPUTS,
    compiler_options,
    result_jacobian,
)

#: Every default-case run reaches line stretch, so the elastic lines' results are
#: among them.
OUTPUTS = (*DIFFERENTIABLE_OUTPUTS, *ELASTIC_OUTPUTS)

#: Derivatives of the snatch load held to a tighter tolerance (2e-7 relative;
#: measured at rtol 1e-11: 2.7e-8 at worst, the drogue's drag area).
SNATCH_TIGHT = {
    "mortar": ("mortar.ejection_velocity", "bag.mass", "snatch.stiffness"),
    "drogue": ("drogue.drag_area", "snatch.damping_ratio", "snatch.stiffness"),
    "rocket": ("rocket.total_impulse", "bag.mass", "snatch.elastic_length"),
}

#: How far an output's value can be off where it is constant by construction (the
#: line-stretch load at a release: the release load to the event's interpolation,
#: measured under 2e-11 N), which a central difference divides by its step (N).
VALUE_NOISE = {"line_stretch_load": 1e-10, "snatch_load": 1e-10}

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


# The default case without [inflation] (its derivatives are test_inflation.py's).
_DEFAULT = case_from_dict(without_inflation(case_to_dict(default_case())))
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

#: The canopy held in the bag at line stretch: released at 3 kN (the mortar; the
#: rocket, whose burnout at 0.867 s falls in the hold), or never (the mortar's
#: canopy retained: the run ends at the hold's peak).
#: The elastic length is set inside the canopy (36 m): at the lines' length (the
#: default case's 30 m) min(x_d, l_e) has a kink at line stretch, where the
#: derivative with respect to it is the mean of its two sides.
HOLDS = {
    "mortar-release": {
        "bag.canopy_release_load": 3000.0,
        "snatch.elastic_length": 36.0,
    },
    "rocket-release": {
        "bag.canopy_release_load": 3000.0,
        "rocket.total_impulse": 2600.0,
        "snatch.elastic_length": 36.0,
    },
    "mortar-locked": {
        "bag.canopy_release_load": 1e9,
        "snatch.elastic_length": 36.0,
    },
}


def _with_hold(d, name):
    for path, value in HOLDS.get(name, {}).items():
        table, key = path.split(".")
        d[table][key] = value
    return d


HOLDS["drogue-release"] = {
    "bag.canopy_release_load": 3000.0,
    "snatch.elastic_length": 36.0,
}

#: The parameters checked across a hold: the system's own, the lines', the masses
#: the hold arrests and the release load (every reported one is checked above
#: without a hold, with the same programs).
PARAMETERS["mortar-release"] = [
    "mortar.ejection_velocity",
    "snatch.stiffness",
    "snatch.damping_ratio",
    "snatch.elastic_length",
    "parachute.sections[0].length",
    "parachute.sections[1].mass",
    "bag.mass",
    "bag.canopy_release_load",
    "vehicle.mass",
    "flight.flight_path_angle",
]
PARAMETERS["rocket-release"] = [
    "rocket.total_impulse",
    "rocket.thrust",
    "snatch.stiffness",
    "parachute.sections[1].mass",
    "bag.mass",
    "bag.canopy_release_load",
]
PARAMETERS["drogue-release"] = [
    "drogue.drag_area",
    "snatch.stiffness",
    "parachute.sections[1].mass",
    "bag.canopy_release_load",
]
PARAMETERS["mortar-locked"] = [
    "mortar.ejection_velocity",
    "snatch.stiffness",
    "snatch.damping_ratio",
    "parachute.sections[1].mass",
    "bag.mass",
    "vehicle.mass",
]


def _values(case):
    """The outputs, from the compiled program that reports their derivatives (its
    values at the shifted cases give the differences: one program per system), by
    one call of it (no derivative asked for)."""
    return result_jacobian(case, paths=())[0]


def _outputs(case, names):
    """The outputs ``names`` of ``case`` (made canonical), by `_values`."""
    values = _values(canonical_case(case))
    return {name: values[name] for name in names}


def _jacobian(case):
    """The forward-mode Jacobian deployjax reports, by output and path."""
    return result_jacobian(case)[1]


def _tight(default_dict, system):
    # Tolerances are array leaves: tightening them reuses the compiled Jacobian.
    default_dict["simulation"].update(rtol=1e-11, atol=1e-11)
    default_dict["mortar"]["ejection_velocity"] = 45.0  # tension stays positive
    default_dict["snatch"]["damping_ratio"] = 0.1  # the damping term's derivatives
    return canonical_case(case_from_dict(default_dict, system=system))


@pytest.fixture(scope="module")
def cases():
    import tomllib

    from conftest import DEFAULT_CASE

    out = {}
    for name in PARAMETERS:
        # The deployment's outputs (the opening load's derivatives are
        # test_inflation.py's): without [inflation], whose tangent would double the
        # programs' compile time.
        d = _with_hold(without_inflation(tomllib.loads(DEFAULT_CASE.read_text())), name)
        if name.endswith("-us1976"):
            d = _descending_us1976(d)
        case = _tight(d, name.split("-")[0])
        values, jacobian, _ = result_jacobian(case)
        out[name] = (case, jacobian, values)
    # The Jacobian's values are the simulation's (the differences use them); the
    # two programs differ in rounding (measured: 1.5e-16 relative, the snatch load).
    plain = simulate(out["mortar"][0], save_series=False)
    for name in OUTPUTS:
        expected = float(getattr(plain, name))
        assert out["mortar"][2][name] == pytest.approx(expected, rel=1e-14), name
    return out


@pytest.mark.parametrize(
    "system,path", [(s, p) for s, paths in PARAMETERS.items() for p in paths]
)
def test_gradient_matches_central_difference(cases, system, path):
    case, jacobian, values = cases[system]
    value = float(get_parameter(case, path))
    # A parameter at 0 (a flight-path angle, a rate) is stepped by 1e-3 of its unit:
    # at 1e-5 the difference of a weak dependence (the line-stretch time on the
    # flight-path angle, 2e-5 s/deg) is within the solver's noise (3e-4 off).
    size = abs(value) or 100.0
    step = 1e-5 * size
    differences = parameter_difference(
        lambda moved: _outputs(moved, OUTPUTS), case, path, step
    )
    for name in OUTPUTS:
        ad = jacobian[name][path]
        fd = differences[name]
        scale = max(abs(fd), 1e-6 * abs(float(values[name])) / size, 1e-9)
        assert np.isfinite(ad)
        # A load that is the release load at the release (R, constant) carries the
        # event's interpolation error into the difference: measured under 2e-11 N.
        noise = VALUE_NOISE.get(name, 0.0) / step
        assert abs(ad - fd) <= 1e-4 * scale + noise, (name, ad, fd)
        if name == "snatch_load" and path in SNATCH_TIGHT.get(system, ()):
            assert ad == pytest.approx(fd, rel=2e-7), (name, ad, fd)


# 40-90 s of compiling a reverse-mode program of its own: in the slow tier
# (`pytest -m slow`, run by CI), so that the suite stays under 10 minutes.
@pytest.mark.slow
def test_reverse_mode_under_vmap_across_stalls_time_limit_and_full_stretch(cases):
    # Reverse mode (jax.grad through diffrax's checkpointed loop) under vmap, over a
    # batch that mixes a stall at the start, a stall in the lines, the time limit
    # and full stretch with its snatch phase: one backward pass of a weighted sum
    # of every output, against each element's unbatched forward-mode Jacobian.
    case, _, _ = cases["mortar"]
    velocities = jnp.array([0.0, 9.0, 45.0, 38.0, 45.0])
    limits = jnp.array([20.0, 20.0, 0.05, 20.0, 20.0])  # the third: time limit
    weights = {"deployment_time": 1.0, "rate_at_end": 0.3, "min_tension": 1e-3}
    weights |= {"deployed_length": 0.7, "vehicle_velocity_at_end": 0.1}
    # NaN short of line stretch: their terms too.
    weights |= {"snatch_load": 1e-4, "line_stretch_load": 1e-4}
    weights |= {"line_stretch_time": 0.5}

    def build(velocity, limit):
        c = eqx.tree_at(lambda c: c.mortar.ejection_velocity, case, velocity)
        return eqx.tree_at(lambda c: c.simulation.time_limit, c, limit)

    def weighted(c):
        result = simulate_case(c, save_series=False)
        total = sum(w * getattr(result, name) for name, w in weights.items())
        return total, (result.status, result.snatch_load)

    batch = jax.vmap(build)(velocities, limits)
    # Compiled as deployjax compiles its own programs (40 s instead of 51 s).
    backward = eqx.filter_jit(
        jax.vmap(jax.grad(weighted, has_aux=True)),
        compiler_options=compiler_options(),
    )
    grad, (status, snatch) = backward(batch)
    names = status_names(status)
    assert names == ["stall", "stall", "time_limit", "full_stretch", "full_stretch"]
    snatch = np.asarray(snatch)
    assert np.isnan(snatch[:3]).all() and np.isfinite(snatch[3:]).all()
    for leaf in jax.tree.leaves(grad):
        assert np.all(np.isfinite(np.asarray(leaf)))
    # Each element's gradient equals the unbatched derivative; a result that does
    # not exist (the loads short of line stretch) contributes nothing.
    paths = ("mortar.ejection_velocity", "vehicle.mass", "simulation.time_limit")
    paths += ("snatch.stiffness", "bag.mass")
    for i in range(len(velocities)):
        values, single, _ = result_jacobian(
            canonical_case(build(velocities[i], limits[i]))
        )
        assert np.isfinite(values["snatch_load"]) == (i >= 3)
        for path in paths:
            expected = sum(
                w * single[name][path]
                for name, w in weights.items()
                if np.isfinite(values[name])
            )
            np.testing.assert_allclose(
                get_parameter(grad, path)[i], expected, rtol=1e-9, atol=1e-12
            )


def test_stall_time_gradient(cases):
    # A stall's time is located by root finding, so it is differentiable too.
    case, _, _ = cases["mortar"]
    case = canonical_case(set_parameter(case, "mortar.ejection_velocity", 9.0))
    jac = _jacobian(case)
    names = ("deployment_time", "deployed_length")
    differences = parameter_difference(
        lambda moved: _outputs(moved, names),
        case,
        "mortar.ejection_velocity",
        1e-5 * 9.0,
    )
    for name in names:
        fd = differences[name]
        ad = jac[name]["mortar.ejection_velocity"]
        assert abs(ad - fd) <= 1e-4 * abs(fd), (name, ad, fd)
