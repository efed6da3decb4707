"""`deployjax.gradient`: one result's value and derivatives from the stored batched
forward-mode program, against the simulation's value, central differences of the
simulation and (slow tier) reverse mode; and its refusals."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import parameter_difference

from deployjax import (
    Gradient,
    default_case,
    get_parameter,
    gradient,
    parameter_paths,
    set_parameters,
    simulate,
    simulate_case,
    status_name,
)

#: Parameters whose derivatives `gradient` does not give.
NOT_READ = ("constraints.", "optimize.", "simulation.rtol", "simulation.atol")


@pytest.fixture(scope="module")
def tight_case():
    # Tolerances are array leaves: tightening them reuses the compiled programs.
    return set_parameters(
        default_case(), {"simulation.rtol": 1e-11, "simulation.atol": 1e-11}
    )


def _min_tension(case) -> float:
    return float(simulate(case, save_series=False).min_tension)


@pytest.mark.parametrize("ejection_velocity", [38.0, 12.0])
def test_value_status_and_derivatives_against_the_simulation(
    tight_case, ejection_velocity
):
    # 38 m/s reaches full stretch with slack lines; 12 m/s stalls before line
    # stretch: a run that fails physically still has a value, a status and
    # derivatives.
    case = set_parameters(tight_case, {"mortar.ejection_velocity": ejection_velocity})
    g = gradient(case, "min_tension")
    assert isinstance(g, Gradient) and g.output == "min_tension"
    plain = simulate(case, save_series=False)
    assert g.status == status_name(plain.status)
    assert g.status == ("full_stretch" if ejection_velocity > 30 else "stall")
    assert g.value == pytest.approx(float(plain.min_tension), rel=1e-13)
    # Every parameter of the case the run reads: not the requirements, the
    # optimizer's settings nor the solver's tolerances.
    assert set(g.derivatives) == {
        p for p in parameter_paths(case) if not p.startswith(NOT_READ)
    }
    for path, derivative in g.derivatives.items():
        value = float(get_parameter(case, path))
        size = abs(value) or 100.0
        step = 1e-5 * size
        fd = parameter_difference(_min_tension, case, path, step)
        scale = max(abs(fd), 1e-6 * abs(g.value) / size, 1e-9)
        assert np.isfinite(derivative), path
        assert abs(derivative - fd) <= 1e-4 * scale, (path, derivative, fd)


def test_refusals_name_the_argument():
    case = default_case()
    with pytest.raises(ValueError, match=r"output: 'tension' is not a differentiable"):
        gradient(case, "tension")
    # A wrong type: the suite's runtime type checker (a TypeError) or, without it,
    # gradient's own check; either names the argument.
    with pytest.raises((TypeError, ValueError), match="output"):
        gradient(case, 3)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"paths: 'mortar\.speed' not a parameter"):
        gradient(case, paths=["mortar.speed"])
    with pytest.raises(ValueError, match=r"paths: 'constraints\.min_tension' not"):
        gradient(case, paths=["constraints.min_tension"])
    with pytest.raises(ValueError, match="paths: empty"):
        gradient(case, paths=[])
    with pytest.raises(ValueError, match="paths: a parameter is named twice"):
        gradient(case, paths=["bag.mass", "bag.mass"])
    with pytest.raises(ValueError, match="paths: must be a sequence"):
        gradient(case, paths="bag.mass")
    with pytest.raises(TypeError, match="case"):
        gradient({"mortar": {}})  # type: ignore[arg-type]


#: The results compared with reverse mode: the minimum tension (the tracker's
#: polish), the snatch load (the elastic lines' peak) and the opening load (the
#: inflation's peak).
REVERSE_OUTPUTS = ("min_tension", "snatch_load", "opening_load")


# Reverse mode's program compiles for 60-90 s on 2 cores: in the slow tier.
@pytest.mark.slow
def test_equal_to_reverse_mode_on_every_parameter():
    case = default_case()
    paths = tuple(gradient(case, "min_tension").derivatives)
    every = parameter_paths(case)
    values = jnp.asarray([float(every[p]) for p in paths])

    def outputs(values):
        designed = set_parameters(case, dict(zip(paths, values, strict=True)))
        run = simulate_case(designed, save_series=False)
        return jnp.stack([getattr(run, name) for name in REVERSE_OUTPUTS])

    reverse = np.asarray(jax.jit(jax.jacrev(outputs))(values))
    for i, name in enumerate(REVERSE_OUTPUTS):
        g = gradient(case, name)
        forward = np.array([g.derivatives[p] for p in paths])
        # Measured: 3.5e-15 relative at most (the minimum tension).
        np.testing.assert_allclose(
            forward, reverse[i], rtol=1e-10, atol=0, err_msg=name
        )


@pytest.mark.slow
def test_a_result_that_does_not_exist_has_no_derivatives():
    # At 12 m/s the pack stalls before line stretch: no snatch load (NaN), and so
    # no derivatives of it.
    case = set_parameters(default_case(), {"mortar.ejection_velocity": 12.0})
    g = gradient(case, "snatch_load")
    assert g.status == "stall"
    assert np.isnan(g.value)
    assert all(np.isnan(d) for d in g.derivatives.values())
    assert np.isnan(float(simulate(case, save_series=False).snatch_load))
