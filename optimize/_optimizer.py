"""Gradient-based design of a deployment system with optax.

The problem: minimize the objective (:func:`optimize.objective`, system weight plus
reaction-load structure) over the design variables, within their bounds, subject to
the constraint margins of :func:`optimize.constraint_margins` being >= 0.

Method:

1. **Augmented Lagrangian** (Powell-Hestenes-Rockafellar, for inequalities) of the
   scaled objective and margins, minimized by projected Adam (optax) in normalised
   coordinates ``z`` in [0, 1] (logarithmic between positive bounds); multipliers are
   updated after each inner run and the penalty grows when the violation does not
   shrink, so the iterates converge onto the constraint boundary rather than near it.
   Value and gradient come from one forward-mode pass through the diffrax simulation
   (``jax.jacfwd``; few design variables), compiled once per case structure.
   The margins are the simulation's own: min T_V is the exact continuous-time
   minimum with its envelope-theorem derivative, smooth except where the location of
   the minimum jumps from one local minimum to another.
2. **Polish**: Gauss-Newton projection of the iterate onto the active constraints
   (those with a positive multiplier or a near-zero margin), to a margin of 1e-8 of
   each constraint's scale.
3. **Verification** by the plain simulation (:func:`optimize.exact_margins`). A design
   that fails it is replaced by the point closest to it, on the segment to the best
   feasible iterate, that passes (bisection); with no feasible iterate at all the
   result is reported infeasible: the iterate that violates the fewest constraints
   (then the least), with every violated constraint and its margin. A design
   reported feasible always passes the plain simulation.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from deployjax import (
    FORWARD_MODE,
    STANDARD_GRAVITY,
    Case,
    DesignVariable,
    get_parameter,
    reaction_load,
    set_parameters,
    simulate,
    simulate_case,
    status_name,
)
from deployjax._simulate import canonical_case

from ._constraints import CONSTRAINTS, exact_margins, margins_from_result
from ._objective import objective, weight_breakdown
from ._variables import design_variables

#: Scaled margin the polish aims at (a hair inside the feasible side).
_POLISH_TARGET = 1e-8
#: Scaled margin below which a constraint counts as active.
_ACTIVE = 1e-4
#: Most multiplier updates (the iteration budget usually ends the run first).
_MAX_OUTER = 60


def _design_values(z, lows, highs, log, xp=jnp):
    """Design values from normalised coordinates z in [0, 1]: linear between the
    bounds, in log space where ``log`` (positive bounds). ``xp`` is ``jax.numpy``
    inside the compiled evaluator and ``numpy`` on the host."""
    log = xp.asarray(log)
    low, high = (xp.where(log, xp.log(xp.where(log, x, 1.0)), x) for x in (lows, highs))
    scaled = low + z * (high - low)
    # exp only where log: a linear value's exp may overflow (and NaN its gradient).
    return xp.where(log, xp.exp(xp.where(log, scaled, 0.0)), scaled)


def _design_coordinates(values, lows, highs, log):
    """Inverse of :func:`_design_values` (NumPy), clipped to [0, 1]."""
    log = np.asarray(log)
    values = np.clip(values, lows, highs)
    low, high, scaled = (
        np.where(log, np.log(np.where(log, x, 1.0)), x) for x in (lows, highs, values)
    )
    return np.clip((scaled - low) / (high - low), 0.0, 1.0)


@eqx.filter_jit
def _evaluate(z, case, lows, highs, paths, log):
    """(objective and margins, their Jacobian in z, status), by forward mode."""

    def outputs(z):
        values = _design_values(z, lows, highs, log)
        designed = set_parameters(case, {p: values[i] for i, p in enumerate(paths)})
        result = simulate_case(designed, save_series=False, adjoint=FORWARD_MODE)
        margins = margins_from_result(designed, result)
        out = jnp.stack([objective(designed), *(margins[c] for c in CONSTRAINTS)])
        return out, (out, result.status)

    jacobian, (out, status) = jax.jacfwd(outputs, has_aux=True)(z)
    return out, jacobian, status


#: optax's L-BFGS preconditioner (the search direction of the inner problems).
_LBFGS = optax.scale_by_lbfgs(memory_size=8)


@jax.jit
def _lbfgs_direction(gradient, state, z):
    """The L-BFGS preconditioned gradient at z, and the updated memory."""
    return _LBFGS.update(gradient, state, z)


@dataclasses.dataclass(frozen=True)
class Iteration:
    """One evaluation of the optimizer: its design, objective (N), margins and the
    largest scaled violation (0 when every constraint holds)."""

    iteration: int
    design: dict[str, float]
    objective: float
    margins: dict[str, float]
    violation: float
    status: str


@dataclasses.dataclass(frozen=True)
class OptimizedDesign:
    """The result of :func:`optimize_design`.

    Attributes:
        system: ``"mortar"``, ``"drogue"`` or ``"rocket"``.
        design: the design variables' values, by parameter path.
        bounds: each design variable's (low, high).
        weight: the objective's components (:func:`optimize.weight_breakdown`, N),
            ``"total"`` included.
        objective: ``weight["total"]`` (N).
        feasible: whether the design meets every constraint in the plain simulation.
        status: the plain simulation's status at the design (``"full_stretch"``...).
        margins: every constraint's margin at the design, from the plain simulation
            (>= 0: met).
        min_tension, deployment_time, reaction_load: the plain simulation's minimum
            T_V (N), time of full stretch (s) and peak reaction load (N, eq. (9)).
        active: constraints within a hair (1e-4 of their scale) of their bound.
        violated: constraints not met (empty when feasible).
        at_bounds: design variables at one of their bounds.
        iterations: optimizer iterations (gradient evaluations) run.
        history: every iteration, for convergence plots.
        case: the case with the design applied.
    """

    system: str
    design: dict[str, float]
    bounds: dict[str, tuple[float, float]]
    weight: dict[str, float]
    objective: float
    feasible: bool
    status: str
    margins: dict[str, float]
    min_tension: float
    deployment_time: float
    reaction_load: float
    active: tuple[str, ...]
    violated: tuple[str, ...]
    at_bounds: tuple[str, ...]
    iterations: int
    history: tuple[Iteration, ...]
    case: Case = dataclasses.field(repr=False)

    def to_json(self) -> dict:
        """The ``deployjax optimize --json`` object."""
        breakdown = {k: v for k, v in self.weight.items() if k != "total"}
        return {
            "system": self.system,
            "design": self.design,
            "bounds": {p: list(b) for p, b in self.bounds.items()},
            "weight": {"total": self.weight["total"], "breakdown": breakdown},
            "objective": self.objective,
            "feasible": self.feasible,
            "constraints": {
                "status": self.status,
                "min_tension": self.min_tension,
                "deployment_time": self.deployment_time,
                "reaction_load": self.reaction_load,
            },
            "margins": self.margins,
            "active": list(self.active),
            "violated": list(self.violated),
            "at_bounds": list(self.at_bounds),
            "iterations": self.iterations,
        }


class _Problem:
    """The design problem in normalised coordinates (host side)."""

    def __init__(self, case: Case, variables: tuple[DesignVariable, ...]):
        self.original = case
        # Compile for the case without its study settings (static structure the
        # simulation does not read); the design is set by path.
        self.case = canonical_case(case.without_study_settings())
        self.paths = tuple(v.parameter for v in variables)
        self.lows = np.array([float(v.low) for v in variables])
        self.highs = np.array([float(v.high) for v in variables])
        self.log = tuple(bool(low > 0) for low in self.lows)
        constraints = case.constraints
        pack_weight = (case.parachute.total_mass + case.bag.mass) * STANDARD_GRAVITY
        max_time = float(constraints.max_deployment_time)
        #: Each margin's scale: the pack weight for tension, the mean rate of a
        #: deployment within the time limit for the rate, the limits themselves.
        self.scales = np.array(
            [
                max(float(pack_weight), abs(float(constraints.min_tension)), 1.0),
                max(float(case.parachute.total_length) / max_time, 1.0),
                max_time,
                float(constraints.max_reaction_load),
            ]
        )
        self.evaluations = 0

    def values(self, z) -> np.ndarray:
        return np.asarray(
            _design_values(np.asarray(z), self.lows, self.highs, self.log, xp=np)
        )

    def coordinates(self, values) -> np.ndarray:
        return _design_coordinates(
            np.asarray(values, float), self.lows, self.highs, np.array(self.log)
        )

    def design(self, z) -> dict[str, float]:
        return dict(zip(self.paths, map(float, self.values(z)), strict=True))

    def evaluate(self, z):
        """(objective, margins, d objective / dz, d margins / dz, status)."""
        self.evaluations += 1
        out, jacobian, status = _evaluate(
            jnp.asarray(z, float),
            self.case,
            self.lows,
            self.highs,
            self.paths,
            self.log,
        )
        out, jacobian = np.asarray(out), np.asarray(jacobian)
        return out[0], out[1:], jacobian[0], jacobian[1:], status_name(status)

    def designed_case(self, z) -> Case:
        return canonical_case(set_parameters(self.case, self.design(z)))

    def verify(self, z) -> dict[str, float]:
        """The plain simulation's margins at z."""
        return exact_margins(self.designed_case(z))


def _feasible(margins: Mapping[str, float]) -> bool:
    return all(margins[c] >= 0 for c in CONSTRAINTS)


def optimize_design(
    case: Case,
    *,
    system: str | None = None,
    variables: tuple[DesignVariable, ...] | None = None,
    start: Mapping[str, float] | None = None,
    max_iterations: int = 400,
    max_step: float = 0.2,
    tolerance: float = 1e-6,
    callback: Callable[[Iteration], None] | None = None,
) -> OptimizedDesign:
    """The lightest design of ``system`` that meets the case's ``[constraints]``.

    Args:
        case: the case; its ``[constraints]`` are the requirements and its
            ``[optimize]`` table the structural allowance and extra variables.
        system: the system to design (default ``case.deployment.system``).
        variables: the design variables (default :func:`optimize.design_variables`).
        start: starting values by path (default: the case's values, clipped into the
            bounds).
        max_iterations: most evaluations (value and gradient) of the augmented
            Lagrangian phase, line-search trials included.
        max_step: longest step in normalised coordinates (the bounds are 0 and 1).
        tolerance: convergence tolerance: projected gradient of the inner problems,
            scaled violation and relative change of the objective between multiplier
            updates.
        callback: called with every :class:`Iteration` (progress bars).

    See the module docstring for the method. Compiles once per case structure and
    set of design variables (about 15 s on a 2-core CPU), then runs about 2-4 ms per
    iteration.
    """
    if system is not None:
        case = case.with_system(system)
    system = case.deployment.system
    if variables is None:
        variables = design_variables(case, system)
    if not variables:
        raise ValueError("no design variables")
    problem = _Problem(case, tuple(variables))
    start = dict(start or {})
    unknown = set(start) - set(problem.paths)
    if unknown:
        raise ValueError(f"start: not design variables: {sorted(unknown)}")
    values = [
        float(start[p]) if p in start else float(get_parameter(case, p))
        for p in problem.paths
    ]
    z = problem.coordinates(values)
    scales = problem.scales

    history: list[Iteration] = []
    best_feasible: list = []  # [(objective, z)] of the best feasible iterate

    def evaluate(z):
        """The scaled objective and margins at z and their Jacobians; recorded."""
        f, g, df, dg, status = problem.evaluate(z)
        finite = np.isfinite([f, *g]).all() and np.isfinite(df).all()
        finite = finite and np.isfinite(dg).all()
        if finite:
            margins = dict(zip(CONSTRAINTS, map(float, g), strict=True))
            violation = float(np.max(np.maximum(0.0, -g / scales), initial=0.0))
            item = Iteration(
                len(history), problem.design(z), float(f), margins, violation, status
            )
            history.append(item)
            if callback is not None:
                callback(item)
            if violation == 0.0 and (not best_feasible or f < best_feasible[0][0]):
                best_feasible[:] = [(float(f), np.array(z))]
        return finite, f, g / scales, df, dg / scales[:, None]

    finite, f, g, df, dg = evaluate(z)
    if not finite:
        raise ValueError(
            f"the simulation fails at the starting design {problem.design(z)}"
        )
    objective_scale = max(abs(float(f)), 1.0)
    multipliers = np.zeros(len(CONSTRAINTS))
    penalty = 10.0

    def lagrangian(f, g, df, dg):
        """The augmented Lagrangian and its gradient in z."""
        shifted = np.maximum(0.0, multipliers - penalty * g)
        value = f / objective_scale + np.sum(shifted**2 - multipliers**2) / (
            2 * penalty
        )
        return value, df / objective_scale - shifted @ dg

    last_violation, last_objective = math.inf, math.inf
    still = 0  # consecutive inner solves that did not move
    for _ in range(_MAX_OUTER):
        if problem.evaluations >= max_iterations or still >= 3:
            break
        # Inner problem: projected L-BFGS (optax) with Armijo backtracking.
        start_of_inner = np.array(z)
        value, gradient = lagrangian(f, g, df, dg)
        state = _LBFGS.init(jnp.asarray(z))
        for _ in range(max_iterations):
            projected = z - np.clip(z - gradient, 0.0, 1.0)
            if (
                np.max(np.abs(projected)) < tolerance
                or problem.evaluations >= max_iterations
            ):
                break
            direction, new_state = _lbfgs_direction(
                jnp.asarray(gradient), state, jnp.asarray(z)
            )
            direction = -np.asarray(direction)
            if gradient @ direction >= 0:  # not a descent direction: restart
                direction, new_state = -gradient, _LBFGS.init(jnp.asarray(z))
            size = np.max(np.abs(direction))
            if size > max_step:
                direction *= max_step / size
            step, accepted = 1.0, None
            while step > 1e-10 and problem.evaluations < max_iterations:
                trial = np.clip(z + step * direction, 0.0, 1.0)
                ok, *outputs = evaluate(trial)
                if ok:
                    trial_value, trial_gradient = lagrangian(*outputs)
                    if trial_value <= value + 1e-4 * gradient @ (trial - z):
                        accepted = (trial, outputs, trial_value, trial_gradient)
                        break
                step *= 0.5
            if accepted is None:
                break
            moved = np.max(np.abs(accepted[0] - z))
            z, (f, g, df, dg), value, gradient = accepted
            state = new_state
            if moved < 1e-12:
                break
        still = still + 1 if np.array_equal(z, start_of_inner) else 0
        # Outer update: multipliers, and a larger penalty if the violation stalls.
        violation = float(np.max(np.maximum(0.0, -g), initial=0.0))
        multipliers = np.maximum(0.0, multipliers - penalty * g)
        if (
            violation < tolerance
            and abs(f - last_objective) < tolerance * objective_scale
        ):
            break
        if violation > 0.25 * last_violation:
            penalty = min(10.0 * penalty, 1e8)
        last_violation, last_objective = violation, float(f)

    z = _polish(problem, z, multipliers)
    margins = problem.verify(z)
    if _feasible(margins) and best_feasible:
        # Keep the polished design unless a feasible iterate was lighter.
        lightest, z_lightest = best_feasible[0]
        if lightest < float(objective(problem.designed_case(z))) * (1 - 1e-9):
            z, margins = z_lightest, problem.verify(z_lightest)
    if not _feasible(margins) and best_feasible:
        z = _bisect_to_feasible(problem, z, best_feasible[0][1])
        margins = problem.verify(z)
    elif not _feasible(margins):
        # Infeasible within the bounds: report the iterate that violates the fewest
        # constraints (then the least), which says which constraints conflict.
        def badness(item: Iteration):
            scaled = np.array([item.margins[c] for c in CONSTRAINTS]) / scales
            return (int(np.sum(scaled < 0)), float(np.sum(np.maximum(0.0, -scaled))))

        closest = min(history, key=badness)
        if badness(closest) < badness(history[-1]):
            z = problem.coordinates([closest.design[p] for p in problem.paths])
            margins = problem.verify(z)
    return _result(problem, system, z, margins, history)


def _polish(problem: _Problem, z: np.ndarray, multipliers: np.ndarray) -> np.ndarray:
    """Gauss-Newton projection of z onto the active constraints."""
    f, g, _, dg, _ = problem.evaluate(z)
    scaled = g / problem.scales
    active = (multipliers > 0) | (np.abs(scaled) < 1e-2)
    if not active.any():
        return z
    for _ in range(8):
        residual = scaled[active] - _POLISH_TARGET
        if np.all(np.abs(residual) < 1e-10):
            break
        free = (z > 1e-12) & (z < 1 - 1e-12)
        if not free.any():
            free = np.ones_like(z, bool)
        jacobian = (dg / problem.scales[:, None])[active][:, free]
        step = -np.linalg.pinv(jacobian) @ residual
        candidate = np.array(z)
        candidate[free] = np.clip(z[free] + step, 0.0, 1.0)
        f_new, g_new, _, dg_new, _ = problem.evaluate(candidate)
        if not np.all(np.isfinite([f_new, *g_new])):
            break
        z, g, dg = candidate, g_new, dg_new
        scaled = g / problem.scales
    return z


def _bisect_to_feasible(
    problem: _Problem, z: np.ndarray, feasible: np.ndarray
) -> np.ndarray:
    """The point nearest z on the segment z -> feasible that passes the plain
    simulation (bisection on the segment parameter)."""
    low, high = 0.0, 1.0  # high: feasible end
    for _ in range(40):
        middle = 0.5 * (low + high)
        if _feasible(problem.verify(z + middle * (feasible - z))):
            high = middle
        else:
            low = middle
        if high - low < 1e-9:
            break
    return z + high * (feasible - z)


def _result(problem: _Problem, system: str, z, margins, history) -> OptimizedDesign:
    case = problem.designed_case(z)  # what the compiled functions see
    result = simulate(case, save_series=False)
    weight = {k: float(v) for k, v in weight_breakdown(case).items()}
    scaled = {
        c: margins[c] / s for c, s in zip(CONSTRAINTS, problem.scales, strict=True)
    }
    at_bounds = tuple(
        p
        for p, zi in zip(problem.paths, z, strict=True)
        if zi <= 1e-9 or zi >= 1 - 1e-9
    )
    return OptimizedDesign(
        system=system,
        design=problem.design(z),
        bounds={
            p: (float(lo), float(hi))
            for p, lo, hi in zip(
                problem.paths, problem.lows, problem.highs, strict=True
            )
        },
        weight=weight,
        objective=weight["total"],
        feasible=_feasible(margins),
        status=status_name(result.status),
        margins=margins,
        min_tension=float(result.min_tension),
        deployment_time=float(result.deployment_time),
        reaction_load=float(reaction_load(case)),
        active=tuple(c for c in CONSTRAINTS if 0 <= scaled[c] < _ACTIVE),
        violated=tuple(c for c in CONSTRAINTS if margins[c] < 0),
        at_bounds=at_bounds,
        iterations=len(history),
        history=tuple(history),
        case=canonical_case(set_parameters(problem.original, problem.design(z))),
    )
