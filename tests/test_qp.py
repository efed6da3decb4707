"""The optimizer's quadratic programs (`optimize.internal.solve_qp`, Goldfarb and
Idnani's dual active-set method, and `elastic_step`, the l1-elastic SQP step):
the optimality (KKT) conditions on random strictly convex QPs, agreement with
scipy's SLSQP, inconsistent constraints, and elastic steps solved by hand."""

import numpy as np
import pytest
from scipy.optimize import minimize

from optimize.internal import elastic_step, solve_qp


def _random_qp(rng, n, m):
    a = rng.normal(size=(n, n))
    hessian = a @ a.T + 0.1 * np.eye(n)
    return hessian, rng.normal(size=n), rng.normal(size=(m, n)), rng.normal(size=m) - 1


@pytest.mark.parametrize("seed", range(4))
def test_solution_meets_the_kkt_conditions(seed):
    rng = np.random.default_rng(seed)
    worst = 0.0
    for trial in range(200):
        n, m = int(rng.integers(1, 5)), int(rng.integers(0, 9))
        hessian, gradient, normals, rhs = _random_qp(rng, n, m)
        if trial % 3 == 0 and m > 1:  # a dependent row
            normals[1], rhs[1] = 2 * normals[0], 2 * rhs[0]
        solution = solve_qp(hessian, gradient, normals, rhs)
        if not solution.feasible:
            continue
        x, u = solution.x, solution.multipliers
        slack = normals @ x - rhs
        scale = 1 + np.abs(u).max(initial=0)
        residuals = [
            np.abs(hessian @ x + gradient - normals.T @ u).max(initial=0) / scale,
            np.maximum(0, -slack).max(initial=0),  # primal feasible
            np.maximum(0, -u).max(initial=0),  # dual feasible
            np.abs(slack[u > 0]).max(initial=0),  # complementary
        ]
        worst = max(worst, *residuals)
    # Measured: 3e-12 at most over these seeds.
    assert worst < 1e-10


def test_agrees_with_scipy_slsqp():
    rng = np.random.default_rng(7)
    for _ in range(50):
        n, m = int(rng.integers(1, 4)), int(rng.integers(1, 6))
        hessian, gradient, normals, rhs = _random_qp(rng, n, m)
        solution = solve_qp(hessian, gradient, normals, rhs)
        reference = minimize(
            lambda x, h=hessian, g=gradient: 0.5 * x @ h @ x + g @ x,
            np.zeros(n),
            jac=lambda x, h=hessian, g=gradient: h @ x + g,
            constraints=[
                {
                    "type": "ineq",
                    "fun": lambda x, a=normals, b=rhs: a @ x - b,
                    "jac": lambda x, a=normals: a,
                }
            ],
            method="SLSQP",
            options={"ftol": 1e-14, "maxiter": 500},
        )
        assert solution.feasible == reference.success
        if solution.feasible:
            # SLSQP's accuracy, not ours (the KKT test above bounds ours).
            np.testing.assert_allclose(solution.x, reference.x, atol=1e-6)


def test_inconsistent_constraints_are_reported():
    # x >= 1 and -x >= 0 (x <= 0): no x meets both.
    solution = solve_qp(
        np.eye(1), np.zeros(1), np.array([[1.0], [-1.0]]), np.array([1.0, 0.0])
    )
    assert not solution.feasible


def test_starts_from_a_given_working_set():
    # min x^2 + y^2 - 2y with x >= 0.5 (active at the start) and y <= 0.25.
    solution = solve_qp(
        2 * np.eye(2),
        np.array([0.0, -2.0]),
        np.array([[1.0, 0.0], [0.0, -1.0]]),
        np.array([0.5, -0.25]),
        initial_active=np.array([0]),
    )
    np.testing.assert_allclose(solution.x, [0.5, 0.25], atol=1e-14)
    np.testing.assert_allclose(solution.multipliers, [1.0, 1.5], atol=1e-14)


@pytest.mark.parametrize(
    ("penalty", "expected"),
    [
        # min p^2 + p + penalty * max(0, 1 - p) over -0.5 <= p <= 0.5, by hand:
        # where p < 1 the slope is 2p + 1 - penalty, zero at p = (penalty - 1) / 2.
        (10.0, 0.5),  # (9 / 2 beyond the box: the upper bound)
        (0.5, -0.25),
        (1.6, 0.3),
    ],
)
def test_elastic_step_by_hand(penalty, expected):
    step = elastic_step(
        np.array([[2.0]]),
        np.array([1.0]),
        np.array([[1.0]]),
        np.array([-1.0]),  # the margin -1 + p >= 0 cannot be met in the box
        np.array([-0.5]),
        np.array([0.5]),
        penalty,
    )
    # The elastic QP's curvature on t (1e-6 of B's) moves the step by 1.25e-6 at
    # most here (measured), the multiplier by 2.5e-6.
    assert step.step[0] == pytest.approx(expected, abs=3e-6)
    assert step.violations[0] == pytest.approx(1 - expected, abs=3e-6)
    assert step.multipliers[0] == pytest.approx(penalty, abs=5e-6)


def test_elastic_step_is_the_plain_step_where_the_linearization_can_be_met():
    # min p^2 - 2p (unconstrained minimum 1) with 0.25 - p >= 0: p = 0.25, and its
    # multiplier 1.5 whatever the penalty.
    for penalty in (0.1, 10.0):
        step = elastic_step(
            np.array([[2.0]]),
            np.array([-2.0]),
            np.array([[-1.0]]),
            np.array([0.25]),
            np.array([-1.0]),
            np.array([1.0]),
            penalty,
        )
        assert step.step[0] == pytest.approx(0.25, abs=1e-14)
        assert step.multipliers[0] == pytest.approx(1.5, rel=1e-12)
        assert step.violations[0] == 0.0


def test_elastic_step_minimizes_the_penalized_model():
    # Random steps against a brute-force minimization of the (nonsmooth) model.
    rng = np.random.default_rng(3)
    for _ in range(40):
        n, m = int(rng.integers(1, 4)), int(rng.integers(1, 5))
        hessian, gradient, jacobian, _ = _random_qp(rng, n, m)
        margins = 2 * rng.normal(size=m)
        lower, upper = -rng.uniform(0.1, 1, n), rng.uniform(0.1, 1, n)
        penalty = 10.0
        step = elastic_step(hessian, gradient, jacobian, margins, lower, upper, penalty)

        def model(p, h=hessian, g=gradient, a=jacobian, c=margins, r=penalty):
            return 0.5 * p @ h @ p + g @ p + r * np.maximum(0, -(c + a @ p)).sum()

        best = min(
            minimize(
                model,
                start,
                method="Powell",
                bounds=list(zip(lower, upper, strict=True)),
                options={"xtol": 1e-12, "ftol": 1e-14},
            ).fun
            for start in (np.zeros(n), lower, upper, step.step)
        )
        # Measured: at most 3e-9 above (the elastic QP's 1e-6 curvature on t).
        assert model(step.step) <= best + 1e-8
