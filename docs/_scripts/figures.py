"""The figures of the manual's Design, Flight test and Uncertainty pages.

    python docs/_scripts/figures.py [design] [flight-test] [uncertainty]

writes (all three without arguments, into docs/figures/):

* ``trade-designs.png``, ``trade-weights.png``: the default case's trade study,
  each system's optimized design against time (through the snatch and the
  inflation, with the limits) and its weight breakdown (Design page);
* ``pepp-flight.png``: the built-in PEPP case (NASA TM X-1451) against time, with
  the flight's events marked beside the model's (Flight test page);
* ``failure-probability.png``: the built-in dispersed case's probability of
  failure against the mortar's nominal ejection velocity, with 95 % intervals
  (Uncertainty page).

Run it after a change to the model or to the cases, and commit the figures; the
suite checks that every page shows its figure (tests/test_docs.py) but does not run
this (a trade study and a Monte-Carlo sweep: minutes on 2 cores). Each figure's
numbers are the ones the pages quote, from the same functions.
"""

from __future__ import annotations

import sys
from importlib import resources
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import deployjax as dj  # noqa: E402

FIGURES = Path(__file__).resolve().parents[1] / "figures"

#: TM X-1451's events after mortar fire (s), and its opening load (N).
FLIGHT_EVENTS = {
    "line stretch": 0.37,
    "inflation begins": 0.47,
    "peak opening load": 0.94,
}
FLIGHT_OPENING_LOAD = 17400.0
FLIGHT_LINE_STRETCH_LOAD = 5650.0

#: The Monte-Carlo sweep of the Uncertainty page: nominal ejection velocities (m/s)
#: and samples per velocity.
VELOCITIES = (38.0, 39.0, 40.0, 41.0, 42.0, 43.0, 44.0, 45.0, 46.0)
SAMPLES = 20_000


def _builtin(name: str) -> dj.Case:
    with resources.as_file(resources.files("deployjax") / "cases" / name) as path:
        return dj.load_case(path)


def design() -> None:
    import optimize as opt

    study = opt.trade_study(dj.default_case())
    opt.plot_designs(study, FIGURES / "trade-designs.png")
    opt.plot_weights(study, FIGURES / "trade-weights.png")
    print(study.table())


def flight_test() -> None:
    case = _builtin("pepp_tmx1451.toml")
    result = dj.simulate(case)
    history = result.history(points_per_step=8)
    snatch = result.snatch_history(points_per_step=8)
    inflation = result.inflation_history(points_per_step=8)
    fig, ax = plt.subplots(figsize=(8.0, 4.6), layout="constrained")
    ax.plot(
        history["t"], history["tension"], color="tab:blue", label="deployment ($T_V$)"
    )
    if snatch is not None:
        ax.plot(
            snatch["t"],
            snatch["tension"],
            color="tab:purple",
            label="hold at full stretch",
        )
    if inflation is not None:
        ax.plot(
            inflation["t"],
            inflation["tension"],
            color="tab:green",
            label="inflation ($T_V$)",
        )
    model = {
        "line stretch": result.line_stretch_time,
        "inflation begins": result.inflation_start_time,
        "peak opening load": result.opening_time,
    }
    for i, (event, flight_time) in enumerate(FLIGHT_EVENTS.items()):
        ax.axvline(
            flight_time,
            color="0.2",
            ls="--",
            lw=0.9,
            label="flight's events (TM X-1451)" if i == 0 else None,
        )
        ax.text(
            flight_time,
            0.98,
            f" {event}\n flight",
            transform=ax.get_xaxis_transform(),
            fontsize=7,
            va="top",
        )
        if model[event] is not None:
            ax.axvline(
                float(model[event]),
                color="tab:red",
                ls=":",
                lw=0.9,
                label="deployjax's events" if i == 0 else None,
            )
    ax.plot(
        [FLIGHT_EVENTS["peak opening load"]],
        [FLIGHT_OPENING_LOAD],
        "k*",
        ms=10,
        label=f"flight: opening load {FLIGHT_OPENING_LOAD:.0f} N",
    )
    ax.plot(
        [FLIGHT_EVENTS["line stretch"]],
        [FLIGHT_LINE_STRETCH_LOAD],
        "kD",
        ms=6,
        label=f"flight: snatch at line stretch {FLIGHT_LINE_STRETCH_LOAD:.0f} N",
    )
    if result.opening_load is not None:
        ax.plot(
            [float(result.opening_time)],
            [float(result.opening_load)],
            "o",
            color="tab:red",
            label=f"deployjax: opening load {float(result.opening_load):.0f} N",
        )
    ax.set_xlabel("time after mortar fire (s)")
    ax.set_ylabel("line tension (N)")
    ax.set_title("PEPP (NASA TM X-1451): deployjax against the flight", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, 0.85))
    fig.savefig(FIGURES / "pepp-flight.png", dpi=120)
    plt.close(fig)


def uncertainty() -> None:
    case = _builtin("dispersed.toml")
    estimate, low, high = [], [], []
    for velocity in VELOCITIES:
        run = dj.monte_carlo(
            dj.set_parameter(case, "mortar.ejection_velocity", velocity),
            SAMPLES,
            seed=1,
        )
        p = run.failure_probability()["any"]
        estimate.append(p["estimate"])
        low.append(p["ci95"][0])
        high.append(p["ci95"][1])
        print(
            f"{velocity:5.1f} m/s: P(failure) = {p['estimate']:.4f} [{p['ci95'][0]:.4f}, {p['ci95'][1]:.4f}]"
        )
    estimate, low, high = map(np.array, (estimate, low, high))
    fig, ax = plt.subplots(figsize=(7.0, 4.2), layout="constrained")
    ax.errorbar(
        VELOCITIES,
        estimate,
        yerr=[estimate - low, high - estimate],
        marker="o",
        capsize=4,
        label=f"{SAMPLES:,} samples each, 95 % Wilson interval",
    )
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.set_xlabel("nominal mortar ejection velocity (m/s)")
    ax.set_ylabel("P(failure): slack lines, stall or late")
    ax.set_title(
        "the built-in dispersed case: failure probability under its dispersions",
        fontsize=10,
    )
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.savefig(FIGURES / "failure-probability.png", dpi=120)
    plt.close(fig)


FIGURE_SETS = {"design": design, "flight-test": flight_test, "uncertainty": uncertainty}

if __name__ == "__main__":
    dj.enable_cache()
    for name in sys.argv[1:] or FIGURE_SETS:
        if name not in FIGURE_SETS:
            sys.exit(f"unknown figure set {name!r}; sets: {', '.join(FIGURE_SETS)}")
        FIGURE_SETS[name]()
        print(f"{name}: done", file=sys.stderr)
