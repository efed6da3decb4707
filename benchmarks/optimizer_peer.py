"""The optimizer's peer: IPOPT (through CasADi, the solver AeroSandbox drives) on
deployjax's own design problems, beside `optimize.optimize_design`.

Both solve the same nonlinear program: the objective (`optimize.objective`) and
the scaled margins of `optimize.constraint_margins` >= 0, in the same normalised
coordinates z in [0, 1], with the same exact first derivatives (one forward-mode
pass per design variable, `optimize.internal.DesignProblem.evaluate`). IPOPT gets
them as CasADi callbacks (a limited-memory Hessian: there are no second
derivatives); an *evaluation* is one simulation with its Jacobian at a new point,
counted alike for both (IPOPT asks for values and Jacobians separately; the
callbacks share one evaluation per point), counted as runs of the shared
evaluator's program, deployjax's polish and verification included. Each answer
is compared with the exact minimum of `optimize.minimum_design` (one variable, by
bracketing on the binding constraint); the rocket's two variables are compared by
their objective.

Run ``python benchmarks/optimizer_peer.py [--case CASE] [--systems a,b]
[--json FILE]``: prints a table (iterations, evaluations, objective, agreement) and
writes the JSON. Needs ``casadi`` (the ``benchmarks`` extra brings it with
AeroSandbox); without it the line says so and the exit status is 1.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


class _Counted:
    """The problem's evaluations at distinct points, remembered by z."""

    def __init__(self, problem):
        self.problem = problem
        self.points: dict[bytes, tuple] = {}

    def __call__(self, z) -> tuple:
        z = np.clip(np.asarray(z, float).ravel(), 0.0, 1.0)
        key = z.tobytes()
        if key not in self.points:
            f, g, df, dg, _ = self.problem.evaluate(z)
            scales = self.problem.scales
            self.points[key] = (
                float(f),
                np.asarray(g) / scales,
                np.asarray(df, float),
                np.asarray(dg) / scales[:, None],
            )
        return self.points[key]


def ipopt_solve(problem, z0, *, tolerance: float = 1e-8, max_iterations: int = 400):
    """IPOPT from z0 on the scaled problem: (z, iterations, evaluations, status)."""
    import casadi

    counted = _Counted(problem)
    n, m = len(z0), len(problem.constraints)
    objective_scale = max(abs(counted(z0)[0]), 1.0)

    class Callback(casadi.Callback):
        """A value (``jacobian`` False: z -> column of ``rows``) or its Jacobian
        (z and the value's placeholder -> ``rows`` by n) of the objective ("f") or
        the margins ("g"), from the problem's one evaluation per point."""

        def __init__(self, name, which, rows, jacobian=False):
            casadi.Callback.__init__(self)
            self.which, self.rows, self.jacobian = which, rows, jacobian
            self.construct(name, {"enable_fd": False})

        def get_n_in(self):
            return 2 if self.jacobian else 1

        def get_n_out(self):
            return 1

        def get_sparsity_in(self, i):
            return casadi.Sparsity.dense(n if i == 0 else self.rows, 1)

        def get_sparsity_out(self, i):
            return casadi.Sparsity.dense(self.rows, n if self.jacobian else 1)

        def eval(self, arg):
            f, g, df, dg = counted(np.asarray(arg[0]))
            if self.which == "f":
                out = df.reshape(1, n) if self.jacobian else f
                return [casadi.DM(out / objective_scale)]
            return [casadi.DM(dg.reshape(m, n) if self.jacobian else g.reshape(m, 1))]

        def has_jacobian(self):
            return not self.jacobian

        def get_jacobian(self, name, inames, onames, opts):
            self._jacobian = Callback(name, self.which, self.rows, jacobian=True)
            return self._jacobian

    f_callback = Callback("objective", "f", 1)
    g_callback = Callback("margins", "g", m)
    z = casadi.MX.sym("z", n)
    solver = casadi.nlpsol(
        "peer",
        "ipopt",
        {"x": z, "f": f_callback(z), "g": g_callback(z)},
        {
            "ipopt.hessian_approximation": "limited-memory",
            "ipopt.tol": tolerance,
            "ipopt.constr_viol_tol": 1e-8,
            "ipopt.max_iter": max_iterations,
            "ipopt.print_level": 0,
            "print_time": False,
        },
    )
    solution = solver(x0=z0, lbx=0.0, ubx=1.0, lbg=0.0, ubg=np.inf)
    stats = solver.stats()
    return (
        np.asarray(solution["x"]).ravel(),
        int(stats["iter_count"]),
        len(counted.points),
        str(stats["return_status"]),
    )


class _Simulations:
    """Counts the runs of the shared evaluator's Jacobian program (a simulation
    with its forward-mode derivatives) while active: what both optimizers pay per
    evaluation, polish and verification included."""

    def __enter__(self):
        from optimize.internal import Evaluator

        self.count, self._original = 0, Evaluator.jacobian

        def counted(evaluator, *args, **kwargs):
            self.count += 1
            return self._original(evaluator, *args, **kwargs)

        Evaluator.jacobian = counted
        return self

    def __exit__(self, *exc):
        from optimize.internal import Evaluator

        Evaluator.jacobian = self._original


def compare(case, system: str) -> dict:
    """deployjax's optimizer and IPOPT on one system of the case."""
    import optimize
    from deployjax import get_parameter
    from optimize.internal import DesignProblem

    designed = case.with_system(system)
    variables = optimize.design_variables(designed, system)
    problem = DesignProblem(designed, tuple(variables))
    z0 = problem.coordinates([float(get_parameter(designed, p)) for p in problem.paths])
    # Compiled (and run once) before either is timed, by another instance: each
    # optimizer's first evaluation, at z0, is counted.
    DesignProblem(designed, tuple(variables)).evaluate(z0)
    start = time.perf_counter()
    with _Simulations() as ours_runs:
        ours = optimize.optimize_design(case, system=system)
    ours_s = time.perf_counter() - start
    start = time.perf_counter()
    with _Simulations() as peer_runs:
        z, iterations, evaluations, status = ipopt_solve(problem, z0)
    peer_s = time.perf_counter() - start
    peer_margins = problem.verify(z)
    peer_objective = float(optimize.objective(problem.designed_case(z)))
    row = {
        "system": system,
        "variables": list(problem.paths),
        "deployjax": {
            "evaluations": ours_runs.count,
            "iterations": ours.iterations,
            "termination": ours.termination,
            "feasible": ours.feasible,
            "objective": ours.objective,
            "design": ours.design,
            "seconds": ours_s,
        },
        "ipopt": {
            "iterations": iterations,
            "evaluations": peer_runs.count,
            "points": evaluations,
            "status": status,
            "feasible": bool(min(problem.scaled(peer_margins)) >= -1e-8),
            "objective": peer_objective,
            "design": problem.design(z),
            "seconds": peer_s,
        },
    }
    row["evaluation_ratio"] = ours_runs.count / max(peer_runs.count, 1)
    if len(problem.paths) == 1:
        exact = optimize.minimum_design(case, system=system)
        row["exact"] = {"value": exact.value, "feasible": exact.feasible}
        for who in ("deployjax", "ipopt"):
            value = row[who]["design"][problem.paths[0]]
            row[who]["relative_error"] = abs(value / exact.value - 1)
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--case", default=None, help="case file (default: built-in)")
    parser.add_argument("--systems", default="mortar,drogue,rocket")
    parser.add_argument("--json", default=str(HERE / "optimizer_peer.json"))
    args = parser.parse_args(argv)
    try:
        import casadi  # noqa: F401
    except ImportError:
        print(json.dumps({"skipped": "casadi is not installed"}))
        return 1
    import deployjax as dj

    case = dj.default_case() if args.case is None else dj.load_case(args.case)
    rows = [compare(case, s) for s in args.systems.split(",")]
    print(
        f"{'system':8} {'deployjax evals':>15} {'IPOPT iters':>11} "
        f"{'IPOPT evals':>11} {'ratio':>6}  objective (deployjax / IPOPT, N)"
    )
    for r in rows:
        ours, peer = r["deployjax"], r["ipopt"]
        print(
            f"{r['system']:8} {ours['evaluations']:>15} {peer['iterations']:>11} "
            f"{peer['evaluations']:>11} {r['evaluation_ratio']:>6.2f}  "
            f"{ours['objective']:.10g} ({ours['termination']}"
            f"{'' if ours['feasible'] else ', infeasible'}) / "
            f"{peer['objective']:.10g} ({peer['status']})"
        )
    Path(args.json).write_text(json.dumps({"rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
