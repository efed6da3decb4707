"""Section ``gradient``: the value-and-gradient of the optimizer's objective
(reverse and forward mode) over the value alone. :func:`gradient_problem` and
:func:`time_compiled` serve the levers section too."""

from __future__ import annotations

import sys
import time

from _common import TARGETS, jitted, ratio_spread, spread
from summary import Rows, fmt


def gradient_problem(case, adjoint_reverse, adjoint_forward):
    """A scalar of the optimizer's outputs, the objective + a quadratic penalty of
    the margins (an augmented Lagrangian with unit multipliers and penalty, every
    constraint term active), as a function of
    the mortar's ejection velocity, and the optimizer's (objective, margins)."""
    import jax.numpy as jnp

    import deployjax as dj
    from optimize import CONSTRAINTS, constraint_margins, objective

    path = "mortar.ejection_velocity"
    constraints = case.constraints
    pack_weight = (case.parachute.total_mass + case.bag.mass) * dj.STANDARD_GRAVITY
    max_time = float(constraints.max_deployment_time)
    scales = jnp.array(
        [
            max(float(pack_weight), abs(float(constraints.min_tension)), 1.0),
            max(float(case.parachute.total_length) / max_time, 1.0),
            max_time,
            float(constraints.max_reaction_load),
        ]
    )
    multipliers, penalty = jnp.ones(4), 1.0

    def outputs(v, adjoint):
        designed = dj.set_parameters(case, {path: v})
        margins = constraint_margins(designed, adjoint=adjoint)
        return jnp.stack([objective(designed), *(margins[c] for c in CONSTRAINTS)])

    def lagrangian(v, adjoint=adjoint_reverse):
        out = outputs(v, adjoint)
        shifted = jnp.maximum(0.0, multipliers - penalty * out[1:] / scales)
        return out[0] / 100.0 + jnp.sum(shifted**2 - multipliers**2) / (2 * penalty)

    return path, outputs, lagrangian


def time_compiled(functions: dict, argument, repeats: int, block: int = 10):
    """Compile each function once, then time them interleaved (so that load on a
    shared machine hits all alike): each measurement is the mean of ``block``
    consecutive calls."""
    import jax

    compile_s, times = {}, {name: [] for name in functions}
    for name, fn in functions.items():
        start = time.perf_counter()
        jax.block_until_ready(fn(argument))
        compile_s[name] = time.perf_counter() - start
    for i in range(repeats):
        for name, fn in functions.items():
            start = time.perf_counter()
            for j in range(block):
                jax.block_until_ready(fn(argument + 1e-6 * (i * block + j)))
            times[name].append((time.perf_counter() - start) / block)
    return compile_s, times


#: A quick run's programs: the value and the forward-mode tangent (the reverse
#: mode's and the Jacobian's programs take minutes to compile on a 2-core CPU,
#: through the same objective and margins).
QUICK_PROGRAMS = ("value", "forward_jvp")


def measure(ctx) -> dict:
    """Value-and-gradient of the optimizer's objective over the value alone (a
    quick run: `QUICK_PROGRAMS` only, kept in the store, two blocks of two calls)."""
    import jax
    import jax.numpy as jnp

    import deployjax as dj
    from deployjax import canonical_case

    case = canonical_case(dj.default_case().without_study_settings())
    path, outputs, lagrangian = gradient_problem(case, dj.REVERSE_MODE, dj.FORWARD_MODE)
    v = jnp.asarray(float(dj.get_parameter(case, path)))
    one = jnp.ones_like(v)
    programs = {
        "value": lambda v: lagrangian(v),
        "reverse_value_and_grad": jax.value_and_grad(lambda v: lagrangian(v)),
        "forward_jvp": lambda v: jax.jvp(
            lambda u: lagrangian(u, dj.FORWARD_MODE), (v,), (one,)
        ),
        "optimizer_jacfwd_outputs": lambda v: jax.jacfwd(
            lambda u: outputs(u, dj.FORWARD_MODE)
        )(v),
    }
    functions = {
        name: jitted(ctx, fn, f"gradient.{name}")
        for name, fn in programs.items()
        if not ctx.quick or name in QUICK_PROGRAMS
    }
    repeats = 2 if ctx.quick else 30
    compile_s, times = time_compiled(functions, v, repeats, 2 if ctx.quick else 10)
    value = functions["value"](v)
    gradient = None
    if "reverse_value_and_grad" in functions:
        value, gradient = functions["reverse_value_and_grad"](v)
    _, tangent = functions["forward_jvp"](v)
    h = 1e-4 * float(v)
    fd = (float(functions["value"](v + h)) - float(functions["value"](v - h))) / (2 * h)
    base = times["value"]
    ratios = {
        f"ratio_{label}": ratio_spread(times[name], base)
        for label, name in (
            ("reverse", "reverse_value_and_grad"),
            ("forward", "forward_jvp"),
            ("optimizer_jacfwd", "optimizer_jacfwd_outputs"),
        )
        if name in times
    }
    return {
        "function": "augmented Lagrangian of the optimizer's objective and four "
        "margins (unit multipliers and penalty, all terms active)",
        **(
            {"note": f"quick run: {', '.join(QUICK_PROGRAMS)} only"}
            if ctx.quick
            else {}
        ),
        "variable": path,
        "at": float(v),
        "value": float(value),
        "gradient_reverse": None if gradient is None else float(gradient),
        "gradient_forward": float(tangent),
        "gradient_central_difference": fd,
        "compile_s": compile_s,
        "time_s": {name: spread(t) for name, t in times.items()},
        **ratios,
    }


def rows(sections: dict) -> list[dict]:
    """The summary table's rows of the gradient section."""
    out = Rows()
    add = out.add
    gr = sections.get("gradient", {})
    if gr.get("time_s"):
        add(
            "value of the optimizer's objective (compiled)",
            fmt(gr["time_s"]["value"], 1e3, " ms"),
        )
        for label, key in (
            ("value-and-gradient / value, reverse mode", "ratio_reverse"),
            ("value-and-gradient / value, forward mode (1 variable)", "ratio_forward"),
        ):
            s = gr.get(key)
            add(
                label,
                fmt(s, unit="x", iqr=True),
                f"<= {TARGETS['gradient_ratio']:.0f}x",
                s and s["median"],
                TARGETS["gradient_ratio"],
                larger=False,
            )
        add(
            "  optimizer's jacfwd of objective + 4 margins / value",
            fmt(gr.get("ratio_optimizer_jacfwd"), unit="x", iqr=True),
        )
        compile_s = gr["compile_s"]
        add(
            "  compile: value | reverse | forward (s)",
            " | ".join(
                f"{compile_s[k]:.1f}" if k in compile_s else "n/a"
                for k in ("value", "reverse_value_and_grad", "forward_jvp")
            ),
        )
    return out


if __name__ == "__main__":
    from run import main_section

    sys.exit(main_section("gradient"))
