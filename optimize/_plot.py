"""Figures of the design optimizer: convergence, the trade study's designs and
weights, and the sweeps."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from deployjax import simulate


def _pyplot(path):
    import matplotlib

    if path is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path):
    """Write ``fig`` to ``path`` and close it (a loop of written plots keeps no
    figures open); without a path it is returned open, to be shown."""
    if path is not None:
        fig.savefig(path, dpi=120)
        _pyplot(path).close(fig)
    return fig


def plot_convergence(design, path: str | Path | None = None):
    """Objective, constraint margins and design variables against iteration for one
    [`OptimizedDesign`][optimize.OptimizedDesign] (infeasible iterations shaded). Saves
    to ``path`` when given; returns the figure."""
    plt = _pyplot(path)
    history = design.history
    it = np.array([h.iteration for h in history])
    fig, axes = plt.subplots(
        3, 1, sharex=True, figsize=(7.5, 8.0), layout="constrained"
    )
    infeasible = np.array([h.violation > 0 for h in history])
    axes[0].plot(it, [h.objective for h in history], color="tab:blue")
    axes[0].scatter(
        it[infeasible],
        np.array([h.objective for h in history])[infeasible],
        s=8,
        color="tab:red",
        label="infeasible iterate",
        zorder=3,
    )
    axes[0].axhline(
        design.objective,
        color="0.3",
        ls="--",
        lw=1,
        label=f"reported {design.objective:.4g} N",
    )
    axes[0].set_ylabel("objective: weight (N)")
    axes[0].legend(fontsize=8)
    for c in design.margins:
        values = np.array([h.margins[c] for h in history])
        scale = max(np.max(np.abs(values)), 1e-300)
        axes[1].plot(it, values / scale, label=f"{c} (/{scale:.3g})")
    axes[1].axhline(0, color="k", lw=0.8)
    axes[1].set_ylabel("margin / its largest |value|")
    axes[1].legend(fontsize=8)
    for path_name in design.design:
        values = np.array([h.design[path_name] for h in history])
        axes[2].plot(it, values / design.design[path_name], label=path_name)
    axes[2].set_ylabel("design / reported design")
    axes[2].set_xlabel("iteration (evaluations, rejected trials included)")
    axes[2].legend(fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    verdict = "feasible" if design.feasible else "INFEASIBLE"
    axes[0].set_title(f"{design.system}: {verdict}, {design.iterations} iterations")
    return _save(fig, path)


def plot_designs(study, path: str | Path | None = None):
    """Each system's optimized design against time, one colour per system: the line
    tension at the vehicle through the deployment, with ``min_tension`` (top); the
    line load from line stretch through the snatch and the canopy's inflation, with
    ``max_snatch_load`` and ``max_opening_load`` where the case has them (middle);
    the deployment rate, with ``max_deployment_time`` (bottom). Infeasible designs
    are drawn dashed."""
    plt = _pyplot(path)
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 9.0), layout="constrained")
    loads = False
    colours = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")
    for i, (system, design) in enumerate(study.designs.items()):
        colour = colours[i % len(colours)]
        result = simulate(design.case)
        history = result.history(points_per_step=8)
        style = {"color": colour, "ls": "-" if design.feasible else "--"}
        label = system + ("" if design.feasible else " (infeasible)")
        axes[0].plot(history["t"], history["tension"], label=label, **style)
        axes[2].plot(history["t"], history["rate"], label=label, **style)
        loads |= _plot_line_loads(axes[1], result, history, label, style)
    constraints = next(iter(study.designs.values())).case.constraints
    axes[0].axhline(
        float(constraints.min_tension), color="k", ls=":", lw=1, label="min_tension"
    )
    for limit, name in (
        (constraints.max_snatch_load, "max_snatch_load"),
        (constraints.max_opening_load, "max_opening_load"),
    ):
        if limit is not None and loads:
            axes[1].axhline(float(limit), color="k", ls=":", lw=1, label=name)
    for ax in (axes[0], axes[2]):
        ax.axvline(
            float(constraints.max_deployment_time),
            color="k",
            ls="--",
            lw=0.8,
            label="max_deployment_time",
        )
    axes[0].set_ylabel("line tension at vehicle $T_V$ (N)")
    axes[0].set_title(f"optimized designs: {study.case_name}", fontsize=10)
    if loads:
        axes[1].set_ylabel("line load (N)")
        axes[1].set_title(
            "from line stretch: the snatch and the inflation "
            "(squares: snatch loads; circles: opening loads)",
            fontsize=9,
        )
    else:
        axes[1].set_visible(False)
    axes[2].set_ylabel("deployment rate dx/dt (m/s)")
    for ax in axes:
        ax.set_xlabel("time (s)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    return _save(fig, path)


def _plot_line_loads(ax, result, history, label: str, style: dict) -> bool:
    """One design's line load from line stretch (elastic lines) or full stretch on:
    the deployment's T_V, the hold after full stretch and the inflation; the snatch
    and opening loads marked. False when there is nothing after the deployment."""
    snatch = result.snatch_history(points_per_step=8)
    inflation = result.inflation_history(points_per_step=8)
    if snatch is None and inflation is None and result.line_stretch_time is None:
        return False
    start = float(result.deployment_time)
    if result.line_stretch_time is not None and np.isfinite(
        float(result.line_stretch_time)
    ):
        start = min(start, float(result.line_stretch_time))
    shown = history["t"] >= start - 0.02
    ax.plot(history["t"][shown], history["tension"][shown], label=label, **style)
    for part in (snatch, inflation):
        if part is not None:
            ax.plot(part["t"], part["tension"], **style)
    for load, when, marker in (
        (result.snatch_load, result.snatch_time, "s"),
        (result.opening_load, result.opening_time, "o"),
    ):
        if load is not None and when is not None and np.isfinite(float(load)):
            ax.plot([float(when)], [float(load)], marker, color=style["color"], ms=5)
    return True


def plot_weights(study, path: str | Path | None = None):
    """Stacked bars of each system's weight breakdown (N)."""
    plt = _pyplot(path)
    fig, ax = plt.subplots(figsize=(7.0, 4.5), layout="constrained")
    systems = list(study.designs)
    components = sorted(
        {k for d in study.designs.values() for k in d.weight if k != "total"}
    )
    bottom = np.zeros(len(systems))
    for k in components:
        heights = np.array([study.designs[s].weight.get(k, 0.0) for s in systems])
        ax.bar(systems, heights, bottom=bottom, label=k)
        bottom += heights
    for i, s in enumerate(systems):
        d = study.designs[s]
        ax.annotate(
            "infeasible"
            if not d.feasible
            else ("recommended" if s == study.recommended else ""),
            (i, bottom[i]),
            ha="center",
            va="bottom",
            fontsize=9,
        )
    ax.set_ylabel("weight (N, Earth)")
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    ax.set_title("system weight: hardware and reaction-load structure")
    return _save(fig, path)


def plot_sweep(result, path: str | Path | None = None):
    """Optimized system weights against the swept parameter (infeasible designs are
    gaps), with the recommended system marked."""
    plt = _pyplot(path)
    fig, ax = plt.subplots(figsize=(7.0, 4.5), layout="constrained")
    for system, weights in result.weights.items():
        ax.plot(result.values, weights, marker="o", label=system)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(result.label)
    ax.set_ylabel("optimized weight (N)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(title="(gaps: infeasible)", fontsize=8)
    ax.set_title(f"sweep: {result.name}")
    return _save(fig, path)
