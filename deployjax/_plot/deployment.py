"""Plots of a deployment: the report's Figure 7 panels."""

from pathlib import Path

import numpy as np

from .._engine.result import DeploymentResult
from .._engine.status import status_name
from .._model.case import Case


def plot_deployment(
    result: DeploymentResult, case: Case, path: str | Path | None = None, *, title=None
):
    """Deployed distance, deployment rate and line tension at the vehicle against time
    (the panels of the report's Figure 7), with section ends, the minimum tension and
    the end event marked; with elastic lines (``[snatch]``) the line tension at the
    bag around line stretch and around full stretch below them; with an
    ``[inflation]`` table the load at the vehicle through the snatch and the
    canopy's inflation at the bottom, with the opening load and its limit. Saves to
    ``path`` (format from its suffix) when given; returns the matplotlib figure.
    """
    import matplotlib

    if path is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    history = result.history(points_per_step=8)
    t = history["t"]
    ends = np.cumsum([float(s.length) for s in case.parachute.sections])
    end_time = float(result.deployment_time)
    status = status_name(result.status)

    snatch = result.snatch_history(points_per_step=8)
    inflation = result.inflation_history(points_per_step=8)
    elastic = result.line_stretch_time is not None and "bag_tension" in history
    rows = 3 + (1 if elastic else 0) + (1 if inflation is not None else 0)
    heights = [1.0, 1.0, 1.0] + [1.05] * (rows - 3)
    fig = plt.figure(figsize=(8.5, 2.75 * rows), layout="constrained")
    grid = fig.add_gridspec(rows, 2, height_ratios=heights)
    axes = [fig.add_subplot(grid[0, :])]
    axes += [fig.add_subplot(grid[i, :], sharex=axes[0]) for i in (1, 2)]
    if elastic:
        _plot_line_loads(
            (fig.add_subplot(grid[3, 0]), fig.add_subplot(grid[3, 1])),
            result,
            case,
            history,
            snatch,
        )
    if inflation is not None:
        _plot_opening(
            fig.add_subplot(grid[rows - 1, :]), result, case, history, snatch, inflation
        )
    panels = [
        (history["x"], "Deployed distance x (m)"),
        (history["rate"], "Deployment rate dx/dt (m/s)"),
        (history["tension"], "Line tension at vehicle $T_V$ (N)"),
    ]
    for ax, (values, label) in zip(axes, panels, strict=True):
        ax.plot(
            t, values, color="tab:blue", lw=1.8, marker="o" if len(t) == 1 else None
        )
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.axvline(end_time, color="tab:red", ls="--", lw=1.0)
    _mark_events(axes, history, case, ends, end_time)
    tension_axis = axes[2]
    tension_axis.axhline(float(case.constraints.min_tension), color="k", lw=0.8)
    _shade_slack(tension_axis, history, case)
    tension_axis.plot(
        [float(result.min_tension_time)],
        [float(result.min_tension)],
        "o",
        color="tab:red",
        label=f"min $T_V$ = {float(result.min_tension):.1f} N",
    )
    tension_axis.legend(loc="best", fontsize=9)
    axes[0].text(
        end_time,
        axes[0].get_ylim()[0],
        f"{status}\nt = {end_time:.3f} s ",
        color="tab:red",
        fontsize=9,
        va="bottom",
        ha="right",
        bbox=_LABEL_BOX,
    )
    axes[-1].set_xlabel("Time t (s)")
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    fig.suptitle(
        title or f"{case.name} - {case.deployment.system}\n{_verdict(result, case)}",
        fontsize=11,
    )
    if path is not None:
        fig.savefig(path, dpi=130)
        plt.close(fig)
    return fig


def _shade_slack(ax, history, case: Case) -> None:
    """Where the lines are slack (T_V below ``constraints.min_tension``), shaded."""
    t = history["t"]
    slack = history["tension"] < float(case.constraints.min_tension)
    if slack.any() and len(t) > 1:
        ax.fill_between(
            t,
            0,
            1,
            where=slack,
            transform=ax.get_xaxis_transform(),
            color="tab:red",
            alpha=0.12,
            label="slack: $T_V$ below min_tension",
        )


#: A label's background: the event lines it sits on do not strike through it.
_LABEL_BOX = {"facecolor": "white", "edgecolor": "none", "alpha": 0.85, "pad": 1.0}


def _verdict(result: DeploymentResult, case: Case) -> str:
    """Whether the run meets the case's constraints on it (full stretch, the
    minimum tension, the deployment time, the snatch and opening loads), and which
    it fails: for the figure's title."""
    limits = case.constraints
    failed = []
    status = status_name(result.status)
    if status != "full_stretch":
        failed.append(f"ended by {status}")
    if float(result.min_tension) < float(limits.min_tension):
        failed.append(f"slack lines (min T_V {float(result.min_tension):.4g} N)")
    if limits.max_deployment_time is not None and float(result.deployment_time) > float(
        limits.max_deployment_time
    ):
        failed.append("late")
    for name, value, limit in (
        ("snatch load", result.snatch_load, limits.max_snatch_load),
        ("opening load", result.opening_load, limits.max_opening_load),
    ):
        if value is not None and limit is not None and float(value) > float(limit):
            failed.append(f"{name} {float(value):.4g} N > {float(limit):.4g} N")
    if not failed:
        return "meets its constraints"
    return "FAILS its constraints: " + "; ".join(failed)


def _mark_events(axes, history, case: Case, ends, end_time: float) -> None:
    """Each section's end on the distance panel and its time on the others, and a
    burnout before the end."""
    t = history["t"]
    x_axis = axes[0]
    for i, (section, end) in enumerate(zip(case.parachute.sections, ends, strict=True)):
        x_axis.axhline(end, color="0.6", ls=":", lw=1.0)
        x_axis.annotate(
            f"end of {section.name}",
            (t[0], end),
            xytext=(2, 2),
            textcoords="offset points",
            fontsize=8,
            color="0.4",
            bbox=_LABEL_BOX,
        )
        # Section jumps in time: where x reaches the section's end.
        if i < len(ends) - 1:
            crossing = (
                t[np.argmax(history["x"] >= end - 1e-9)]
                if np.any(history["x"] >= end - 1e-9)
                else None
            )
            if crossing is not None:
                for ax in axes[1:]:
                    ax.axvline(crossing, color="0.6", ls=":", lw=1.0)
    system = case.system
    burnout = system.burnout_time
    if burnout is not None and float(burnout) < end_time:
        for ax in axes[1:]:
            ax.axvline(float(burnout), color="tab:orange", ls="-.", lw=1.0)
        axes[1].annotate(
            "burnout",
            (float(burnout), axes[1].get_ylim()[1]),
            xytext=(3, -12),
            textcoords="offset points",
            fontsize=8,
            color="tab:orange",
        )


def _plot_line_loads(axes, result: DeploymentResult, case: Case, history, snatch):
    """Elastic lines: the line tension at the bag around line stretch (left) and
    around full stretch (right), in ms from each event, with the snatch load, the
    line-stretch load and the limit if the case sets one."""
    assert result.line_stretch_time is not None and result.snatch_load is not None
    assert result.snatch_time is not None and result.line_stretch_load is not None
    times = [history["t"]]
    tensions = [history["bag_tension"]]
    if snatch is not None:
        times.append(snatch["t"])
        tensions.append(snatch["tension"])
    t, tension = np.concatenate(times), np.concatenate(tensions)
    line_time = float(result.line_stretch_time)
    end_time = float(result.deployment_time)
    snatch_time = float(result.snatch_time)
    limit = case.constraints.max_snatch_load
    reached = status_name(result.status) == "full_stretch"
    windows: list[tuple[str, float, float | None]] = [
        ("line stretch", line_time, float(result.line_stretch_load))
    ]
    if reached and float(end_time) > line_time:
        windows.append(("full stretch", end_time, None))
    for ax, (event, start, load) in zip(axes, windows, strict=False):
        if not np.isfinite(start):
            ax.set_axis_off()
            continue
        after = [snatch_time] if abs(snatch_time - start) < 0.5 else []
        stop = max([start + 0.03, *[a + 0.015 for a in after]])
        if event == "line stretch" and not reached:
            stop = max(stop, end_time + 0.01)
        shown = (t >= start - 0.02) & (t <= stop)
        ax.plot((t[shown] - start) * 1e3, tension[shown], color="tab:purple", lw=1.6)
        ax.axvline(0.0, color="0.5", ls=":", lw=1.0)
        if load is not None and np.isfinite(load):
            ax.plot(
                [(_load_time(t, tension, start, stop, load) - start) * 1e3],
                [load],
                "s",
                color="tab:purple",
                label=f"line-stretch load {load:.0f} N",
            )
        if after:
            value = float(result.snatch_load)
            ax.plot(
                [(snatch_time - start) * 1e3],
                [value],
                "o",
                color="tab:red",
                label=f"snatch load {value:.0f} N",
            )
        _limit_line(ax, limit, "max_snatch_load")
        ax.set_xlabel(f"ms after {event} (t = {start:.3f} s)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[0].set_ylabel("Line tension at the bag $T_b$ (N)")
    if len(windows) < 2:
        axes[1].set_axis_off()


def _plot_opening(ax, result: DeploymentResult, case: Case, history, snatch, inflation):
    """The line tension at the vehicle from line stretch (or the last tenth of the
    deployment) through the snatch and the canopy's inflation, with the fill
    shaded, the snatch and opening loads marked and ``max_opening_load`` drawn."""
    assert result.inflation_start_time is not None and result.fill_time is not None
    assert result.opening_load is not None and result.opening_time is not None
    assert result.handbook_opening_load is not None
    start = float(result.deployment_time)
    if result.line_stretch_time is not None and np.isfinite(
        float(result.line_stretch_time)
    ):
        start = float(result.line_stretch_time)
    start = min(start, float(result.deployment_time)) - 0.05
    shown = history["t"] >= start
    ax.plot(
        history["t"][shown],
        history["tension"][shown],
        color="tab:blue",
        lw=1.4,
        label="deployment ($T_V$)",
    )
    if snatch is not None:
        ax.plot(
            snatch["t"],
            snatch["tension"],
            color="tab:purple",
            lw=1.4,
            label="hold after full stretch (lines' $T$)",
        )
    ax.plot(
        inflation["t"],
        inflation["tension"],
        color="tab:green",
        lw=1.8,
        label="inflation ($T_V$)",
    )
    begin = float(result.inflation_start_time)
    ax.axvspan(
        begin,
        begin + float(result.fill_time),
        color="tab:green",
        alpha=0.08,
        label=f"fill, {float(result.fill_time):.3f} s",
    )
    load, when = float(result.opening_load), float(result.opening_time)
    ax.plot(
        [when],
        [load],
        "o",
        color="tab:red",
        label=f"opening load {load:.0f} N (Pflanz {float(result.handbook_opening_load):.0f} N)",
    )
    if (
        result.snatch_load is not None
        and result.snatch_time is not None
        and np.isfinite(float(result.snatch_load))
    ):
        ax.plot(
            [float(result.snatch_time)],
            [float(result.snatch_load)],
            "s",
            color="tab:purple",
            label=f"snatch load {float(result.snatch_load):.0f} N",
        )
    _limit_line(ax, case.constraints.max_opening_load, "max_opening_load")
    ax.set_xlabel("Time t (s)")
    ax.set_ylabel("Line tension (N)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)


def _limit_line(ax, limit, name: str) -> None:
    """The constraint ``name`` (``constraints.<name>``, N) as a dashed line, when
    the case sets it."""
    if limit is not None:
        ax.axhline(
            float(limit),
            color="k",
            ls="--",
            lw=0.8,
            label=f"{name} {float(limit):.0f} N",
        )


def _load_time(t, tension, start, stop, load):
    """When the tension in [start, stop] comes closest to ``load``."""
    inside = (t >= start) & (t <= stop)
    if not inside.any():
        return start
    return float(t[inside][np.argmin(np.abs(tension[inside] - load))])


def plot_fit(fit, time, x, path: str | Path | None = None, *, rate=None):
    """The measured ground-test motion against the fitted model, and the residuals.

    ``fit`` is a `FitResult`; ``time``, ``x`` (and ``rate``) the
    measurements. Saves to ``path`` when given; returns the figure.
    """
    import matplotlib

    if path is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .._studies.groundtest import simulate_ground_test

    model = simulate_ground_test(fit.case).history(points_per_step=8)
    panels = 3 if rate is not None else 2
    fig, axes = plt.subplots(
        panels, 1, sharex=True, figsize=(7.5, 2.6 * panels + 0.6), layout="constrained"
    )
    axes[0].plot(time, x, ".", ms=2, color="0.55", label="measured")
    axes[0].plot(model["t"], model["x"], color="tab:blue", lw=1.5, label="fitted model")
    axes[0].set_ylabel("Deployed distance x (m)")
    axes[0].legend(loc="best", fontsize=9)
    lines = [
        f"{s.name}: F_fr = {s.friction:.4g} ± {s.friction_std:.2g} N, "
        f"K = {s.pressure_parameter:.4g} ± {s.pressure_parameter_std:.2g} s/m"
        for s in fit.sections
    ]
    axes[0].set_title("\n".join(lines), fontsize=8.5)
    if rate is not None:
        axes[1].plot(time, rate, ".", ms=2, color="0.55", label="measured")
        axes[1].plot(model["t"], model["rate"], color="tab:blue", lw=1.5)
        axes[1].set_ylabel("Deployment rate (m/s)")
    residual_axis = axes[-1]
    residual_axis.plot(fit.time, 100.0 * fit.residuals, ".", ms=2, color="tab:red")
    residual_axis.axhline(0.0, color="k", lw=0.8)
    residual_axis.set_ylabel("Residual x_model - x (cm)")
    residual_axis.set_xlabel("Time t (s)")
    residual_axis.set_title(
        f"RMS {100 * fit.residual_rms:.3g} cm over {fit.points} points", fontsize=9
    )
    for ax in axes:
        ax.grid(True, alpha=0.3)
    if path is not None:
        fig.savefig(path, dpi=130)
        plt.close(fig)
    return fig


def plot_monte_carlo(result, path: str | Path | None = None):
    """Histograms of minimum line tension and deployment time of a Monte-Carlo run,
    with the requirements marked, and the failure probabilities with their 95 %
    intervals. Saves to ``path`` when given; returns the figure."""
    import matplotlib

    if path is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4), layout="constrained")
    full = result.status == 0
    axes[0].hist(result.min_tension, bins=60, color="tab:blue")
    axes[0].axvline(
        result.min_tension_required, color="tab:red", ls="--", label="min_tension"
    )
    axes[0].set_xlabel("minimum line tension $T_V$ (N)")
    axes[0].set_ylabel("samples")
    axes[0].legend(fontsize=8)
    axes[1].hist(result.deployment_time[full], bins=60, color="tab:green")
    axes[1].axvline(
        result.max_deployment_time,
        color="tab:red",
        ls="--",
        label="max_deployment_time",
    )
    axes[1].set_xlabel("deployment time, runs reaching full stretch (s)")
    axes[1].legend(fontsize=8)
    probabilities = result.failure_probability()
    modes = list(probabilities)
    estimates = np.array([probabilities[m]["estimate"] for m in modes])
    lo = np.array([probabilities[m]["ci95"][0] for m in modes])
    hi = np.array([probabilities[m]["ci95"][1] for m in modes])
    axes[2].bar(modes, estimates, color="0.6")
    axes[2].errorbar(
        modes,
        estimates,
        yerr=[estimates - lo, hi - estimates],
        fmt="none",
        color="k",
        capsize=4,
    )
    axes[2].set_ylabel("failure probability (95 % Wilson interval)")
    axes[2].set_title(f"{result.samples} samples, seed {result.seed}")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    if path is not None:  # written: closed, as the other plots (no figure leaks)
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig
