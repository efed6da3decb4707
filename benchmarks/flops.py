"""Section ``flops``: floating-point operations per deployment (XLA's cost
analysis of a Tsit5 step and of the saved quantities, times the steps counted per
deployment) against the machine's float64 matmul peak: the compute-bound floor.

The steps are counted per solve (one per segment), accepted and rejected: the
library sums the accepted ones only (``DeploymentResult.num_steps``). While one
function of the benchmark's own is traced, ``diffrax.diffeqsolve`` (diffrax's
public function, which the simulation calls by that name) is wrapped to report each
solve's ``stats`` through ``jax.debug.callback`` (:func:`_counting_diffeqsolve`);
the sum of the accepted steps is checked against ``num_steps``, so that a
simulation that stops calling it fails here instead of counting nothing."""

from __future__ import annotations

import contextlib
import sys

import numpy as np
from _common import dispersed_case, spread, timed
from summary import Rows
from throughput import largest_throughput


def _cost(compiled) -> dict:
    analysis = compiled.cost_analysis()
    if isinstance(analysis, list | tuple):
        analysis = analysis[0] if analysis else {}
    analysis = analysis or {}
    return {
        "flops": float(analysis.get("flops", float("nan"))),
        "transcendentals": float(analysis.get("transcendentals", 0.0)),
        "bytes_accessed": float(analysis.get("bytes accessed", float("nan"))),
    }


@contextlib.contextmanager
def _counting_diffeqsolve(records: list):
    """``diffrax.diffeqsolve`` appending each solve's (accepted, rejected) steps to
    ``records`` when the traced program runs (``jax.debug.callback``), while the
    context is open (the functions traced in it keep the callback)."""
    import diffrax
    import jax

    real = diffrax.diffeqsolve

    def diffeqsolve(*args, **kwargs):
        solution = real(*args, **kwargs)
        jax.debug.callback(
            lambda a, r: records.append((int(a), int(r))),
            solution.stats["num_accepted_steps"],
            solution.stats["num_rejected_steps"],
        )
        return solution

    diffrax.diffeqsolve = diffeqsolve
    try:
        yield
    finally:
        diffrax.diffeqsolve = real


def _step_counts(case, count: int, chunk: int) -> dict:
    """Accepted and rejected steps per segment of samples 0 .. count - 1 of the
    dispersed ``case`` (what monte_carlo simulates), one compiled run each; the
    lockstep figure is what vmapped chunks of ``chunk`` lanes take (each segment
    as long as its longest lane)."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    import deployjax as dj
    from deployjax.internal import compiler_options

    base = dj.canonical_case(case.without_study_settings())
    dynamic, static = eqx.partition(base, eqx.is_array)

    def num_steps(dynamic):
        result = dj.simulate_case(eqx.combine(dynamic, static), save_series=False)
        return result.num_steps

    records: list[tuple[int, int]] = []
    with _counting_diffeqsolve(records):
        lowered = jax.jit(num_steps).lower(dynamic)
    # The options of deployjax's own programs (on a CPU, compiled in 2/3 the time).
    fn = lowered.compile(compiler_options() or None)
    values = dj.draw_samples(case, np.arange(count), seed=0)
    per_sample = []
    for i in range(count):
        records.clear()
        sample = dj.set_parameters(
            base, {p: jnp.asarray(v[i]) for p, v in values.items()}
        )
        steps = int(jax.block_until_ready(fn(eqx.partition(sample, eqx.is_array)[0])))
        jax.effects_barrier()
        counted = sum(a for a, _ in records)
        if not records or counted != steps:
            raise RuntimeError(
                f"sample {i}: the solves counted {counted} accepted steps in "
                f"{len(records)} solves, the result says {steps}: the simulation no "
                "longer calls diffrax.diffeqsolve once per segment (flops.py)"
            )
        per_sample.append(list(records))
    accepted = np.array([[a for a, _ in s] for s in per_sample])  # sample x segment
    rejected = np.array([[r for _, r in s] for s in per_sample])
    total = accepted + rejected
    chunks = [total[i : i + chunk] for i in range(0, count, chunk)]
    lockstep = float(np.mean([c.max(axis=0).sum() for c in chunks]))
    return {
        "samples": count,
        "accepted_per_deployment": spread(accepted.sum(axis=1)),
        "rejected_per_deployment": spread(rejected.sum(axis=1)),
        "accepted_per_segment_mean": accepted.mean(axis=0).tolist(),
        "rejected_per_segment_mean": rejected.mean(axis=0).tolist(),
        "steps_per_segment_mean": total.mean(axis=0).tolist(),
        "steps_per_segment_max": total.max(axis=0).tolist(),
        "mean_steps_per_deployment": float(total.sum(axis=1).mean()),
        "mean_accepted_per_deployment": float(accepted.sum(axis=1).mean()),
        "lockstep_steps_per_chunk_of": chunk,
        "lockstep_steps_per_deployment": lockstep,
        "vmap_step_efficiency": float(total.sum(axis=1).mean()) / lockstep,
    }


def measure(ctx) -> dict:
    """Floating-point operations per deployment and the compute-bound floor (a
    quick run: the steps of four samples, a small matmul)."""
    import diffrax
    import jax
    import jax.numpy as jnp

    import deployjax as dj
    from deployjax import canonical_case, segment_at
    from deployjax.internal import tension_and_rate, vector_field

    case = dispersed_case()
    counts = _step_counts(case, *((4, 2) if ctx.quick else (1024, 1024)))

    plain = canonical_case(dj.default_case())
    segment = segment_at(plain, 0, False)
    dynamics = dj.FlightDynamics()
    y0 = jnp.array([0.0, 38.0, 450.0, 40000.0])
    t0, t1 = jnp.asarray(0.0), jnp.asarray(1e-3)

    def rhs(t, y, case, segment):
        return vector_field(t, y, (case, segment, dynamics))

    solver = diffrax.Tsit5()
    term = diffrax.ODETerm(vector_field)
    state = solver.init(term, t0, t1, y0, (plain, segment, dynamics))

    def step(t0, t1, y, case, segment, state):
        y1, error, dense, _, _ = solver.step(
            term, t0, t1, y, (case, segment, dynamics), state, made_jump=False
        )
        return y1, error, dense

    def save(t, y, case, segment):
        args = (case, segment, dynamics)
        return tension_and_rate(t, y, *args), vector_field(t, y, args)

    cost_rhs = _cost(jax.jit(rhs).lower(t0, y0, plain, segment).compile())
    cost_step = _cost(jax.jit(step).lower(t0, t1, y0, plain, segment, state).compile())
    cost_save = _cost(jax.jit(save).lower(t0, y0, plain, segment).compile())
    stages = 6  # Tsit5: 7 stages, first same as last: 6 new evaluations per step
    per_step = cost_step["flops"] + cost_save["flops"]
    per_deployment = (
        counts["mean_steps_per_deployment"] * cost_step["flops"]
        + counts["mean_accepted_per_deployment"] * cost_save["flops"]
    )
    per_deployment_lockstep = counts["lockstep_steps_per_deployment"] * per_step

    # Machine peak: a large float64 matrix product.
    size = 2048 if jax.devices()[0].platform == "cpu" else 8192
    if ctx.quick:
        size = 256
    key = jax.random.key(0)
    a = jax.random.normal(key, (size, size), dtype=jnp.float64)
    matmul = jax.jit(lambda a, b: a @ b)
    jax.block_until_ready(matmul(a, a))
    times = timed(lambda: matmul(a, a), 1 if ctx.quick else 7)
    peak = 2.0 * size**3 / min(times)
    return {
        "steps": counts,
        "rhs_cost": cost_rhs,
        "tsit5_step_cost": cost_step,
        "save_fn_cost": cost_save,
        "stages_per_step": stages,
        "flops_rhs_x_stages": cost_rhs["flops"] * stages,
        "flops_per_step": per_step,
        "flops_per_deployment": per_deployment,
        "flops_per_deployment_lockstep": per_deployment_lockstep,
        "excluded": "step-size control, event checks and root finding, the minimum "
        "of T_V, buffer writes and loop bookkeeping",
        "peak_flops_matmul_f64": peak,
        "matmul_size": size,
        "matmul_s": spread(times),
        "floor_throughput_per_s": peak / per_deployment,
        "floor_throughput_lockstep_per_s": peak / per_deployment_lockstep,
    }


def rows(sections: dict) -> list[dict]:
    """The summary table's rows of the flops section (with deployjax's
    best throughput over the floor)."""
    out = Rows()
    add = out.add
    largest = largest_throughput(sections)
    fl = sections.get("flops", {})
    if fl.get("flops_per_deployment"):
        steps = fl["steps"]
        add(
            "steps per deployment: accepted + rejected | lockstep (vmap)",
            f"{steps['mean_accepted_per_deployment']:.1f} + "
            f"{steps['mean_steps_per_deployment'] - steps['mean_accepted_per_deployment']:.1f}"
            f" | {steps['lockstep_steps_per_deployment']:.1f} (per segment: "
            + ", ".join(
                f"{a:.1f}+{r:.1f}"
                for a, r in zip(
                    steps["accepted_per_segment_mean"],
                    steps["rejected_per_segment_mean"],
                    strict=True,
                )
            )
            + ")",
        )
        add(
            "FLOPs: per RHS | per step | per deployment",
            f"{fl['rhs_cost']['flops']:.0f} | {fl['flops_per_step']:.0f} | {fl['flops_per_deployment']:.3g}",
        )
        add(
            "machine peak (f64 matmul)",
            f"{fl['peak_flops_matmul_f64'] / 1e9:.1f} GFLOP/s",
        )
        add("compute-bound floor", f"{fl['floor_throughput_per_s']:.3g}/s")
        if largest:
            add("measured / floor", f"{largest[1] / fl['floor_throughput_per_s']:.2e}")
    return out


if __name__ == "__main__":
    from run import main_section

    sys.exit(main_section("flops"))
