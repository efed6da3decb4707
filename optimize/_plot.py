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
    axes[2].set_xlabel("iteration (evaluations, line-search trials included)")
    axes[2].legend(fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    verdict = "feasible" if design.feasible else "INFEASIBLE"
    axes[0].set_title(f"{design.system}: {verdict}, {design.iterations} iterations")
    return _save(fig, path)


def plot_designs(study, path: str | Path | None = None):
    """Line tension at the vehicle and deployment rate against time for each
    system's optimized design (plain simulation), one colour per system."""
    plt = _pyplot(path)
    fig, axes = plt.subplots(
        2, 1, sharex=True, figsize=(7.5, 6.5), layout="constrained"
    )
    for system, design in study.designs.items():
        history = simulate(design.case).history(points_per_step=8)
        label = system + ("" if design.feasible else " (infeasible)")
        axes[0].plot(history["t"], history["tension"], label=label)
        axes[1].plot(history["t"], history["rate"], label=label)
    first = next(iter(study.designs.values()))
    axes[0].axhline(
        float(first.case.constraints.min_tension),
        color="k",
        ls=":",
        lw=1,
        label="min_tension",
    )
    axes[1].axvline(
        float(first.case.constraints.max_deployment_time),
        color="k",
        ls=":",
        lw=1,
        label="max_deployment_time",
    )
    axes[0].set_ylabel("line tension at vehicle $T_V$ (N)")
    axes[1].set_ylabel("deployment rate dx/dt (m/s)")
    axes[1].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_title(f"optimized designs: {study.case_name}")
    return _save(fig, path)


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
