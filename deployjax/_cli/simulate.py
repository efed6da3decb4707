"""``deployjax simulate``: one deployment, its results as text or JSON, the Figure 7 plot."""

import json
import math

from .common import (
    _add_case_arguments,
    _check_outputs,
    _json_number,
    _load,
    _write_and_say,
    _write_outputs,
)


def _result_json(result) -> dict:
    from .._engine.status import status_name

    history = result.history()
    return {
        "status": status_name(result.status),
        "deployment_time": float(result.deployment_time),
        "deployed_length": float(result.deployed_length),
        "rate_at_end": float(result.rate_at_end),
        "vehicle_velocity_at_end": float(result.vehicle_velocity_at_end),
        "min_tension": float(result.min_tension),
        "min_tension_time": float(result.min_tension_time),
        # null without a [snatch] table, or when the run did not reach line stretch.
        **{
            key: None if value is None else _json_number(float(value))
            for key in (
                "line_stretch_time",
                "line_stretch_rate",
                "line_stretch_load",
                "snatch_load",
                "snatch_time",
                "max_strain",
            )
            for value in [getattr(result, key)]
        },
        "snatch_event": _snatch_event(result),
        "series": {
            "t": history["t"].tolist(),
            "x": history["x"].tolist(),
            "rate": history["rate"].tolist(),
            "vehicle_velocity": history["vehicle_velocity"].tolist(),
            "tension": history["tension"].tolist(),
        },
    }


def _snatch_event(result) -> str | None:
    """``"line_stretch"`` or ``"full_stretch"``: where the snatch load occurs; None
    without ``[snatch]`` or short of line stretch."""
    from .._engine.result import SNATCH_EVENTS

    if result.snatch_event is None or not math.isfinite(float(result.snatch_load)):
        return None
    return SNATCH_EVENTS[int(result.snatch_event)]


def _status_line(result) -> str:
    """``status: NAME`` with what it means when the run did not reach full stretch
    (and, for a run that ended at t = 0, that the values are those at the start)."""
    from .._engine.status import Status, status_name

    name = status_name(result.status)
    line = f"status:               {name}"
    if name != "full_stretch":
        # mypy reads an eqx.Enumeration class subscript (the item's message) as a
        # generic alias.
        line += f" ({Status[result.status]})"  # type: ignore[misc]
        if float(result.deployment_time) == 0.0:
            line += "; the run ended at t = 0, the values are those at the start"
    return line


def _cmd_simulate(args) -> int:
    _check_outputs({"--plot": args.plot}, inputs=[args.case], plots=["--plot"])
    case = _load(args)
    from .._engine.simulate import simulate

    result = simulate(case)
    out = _result_json(result)

    def plot(path):
        from .._plot.deployment import plot_deployment

        plot_deployment(result, case, path)

    writers = [("--plot", args.plot, plot)]
    if args.json:
        print(json.dumps(out, allow_nan=False), flush=True)
        return _write_outputs(args.command, writers)
    print(f"case:                 {case.name}")
    print(f"system:               {case.deployment.system}")
    print(_status_line(result))
    print(f"deployment time:      {out['deployment_time']:.6f} s")
    print(f"deployed length:      {out['deployed_length']:.4f} m")
    print(f"rate at end:          {out['rate_at_end']:.4f} m/s")
    print(f"vehicle speed at end: {out['vehicle_velocity_at_end']:.3f} m/s")
    print(
        f"minimum line tension: {out['min_tension']:.3f} N at t = "
        f"{out['min_tension_time']:.6f} s"
    )
    required = float(case.constraints.min_tension)
    if out["min_tension"] < required:
        print(f"  lines go slack: minimum tension is below {required:g} N")
    if out["line_stretch_time"] is not None:
        print(
            f"line stretch:         t = {out['line_stretch_time']:.6f} s, bag at "
            f"{out['line_stretch_rate']:.4f} m/s, load {out['line_stretch_load']:.1f} N"
        )
    if out["snatch_load"] is not None:
        event = (out["snatch_event"] or "").replace("_", " ")
        print(
            f"snatch load:          {out['snatch_load']:.1f} N at t = "
            f"{out['snatch_time']:.6f} s, {event} (strain {out['max_strain']:.5f})"
        )
        limit = case.constraints.max_snatch_load
        if limit is not None and out["snatch_load"] > float(limit):
            print(f"  above constraints.max_snatch_load = {float(limit):g} N")
    return _write_and_say(args.command, writers)


def _add_simulate(commands) -> None:
    """The ``simulate`` command."""
    simulate = commands.add_parser(
        "simulate",
        help="simulate one deployment up to full stretch, stall or the time limit",
        description=(
            "Integrate eqs. (1)-(2) of TN D-5619 up to full stretch, stall or the time "
            "limit; report the end state and the minimum line tension (eq. 4), and "
            "with elastic lines (a [snatch] table) the line stretch and the snatch "
            "load."
        ),
    )
    _add_case_arguments(simulate)
    simulate.add_argument(
        "--plot",
        metavar="FILE",
        help="write the Figure 7 panels (distance, rate, tension vs time) to FILE",
    )
    simulate.set_defaults(func=_cmd_simulate)
