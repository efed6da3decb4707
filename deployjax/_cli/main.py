"""The ``deployjax`` command line."""

import argparse
import json
import math
import os
import sys
import warnings
from pathlib import Path

from .._model.systems import SYSTEMS

_EXIT_BAD_INPUT = 2
#: Exit status when the run exists but the asked-for answer does not (e.g.
#: derivatives of a run whose solver failed); the output says why.
_EXIT_NO_RESULT = 1


class _BadInput(Exception):
    """A user error: printed as one line, exit status 2."""


#: Largest seed (JAX's keys take 64-bit seeds).
MAX_SEED = 2**63 - 1


def integer_option(low: int, high: int):
    """An argparse ``type``: an integer in [low, high]; another value is an error
    naming the option (exit status 2)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected an integer, got {text!r}"
            ) from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be in [{low}, {high}], got {value}")
        return value

    return parse


def _load(args, builtin: str | None = None):
    from .._casefile.errors import CaseError
    from .._casefile.read import default_case, load_case

    system = getattr(args, "system", None)
    try:
        if args.case is None and builtin is None:
            return default_case(system=system)
        if args.case is None and builtin is not None:
            from importlib import resources

            with resources.as_file(
                resources.files("deployjax") / "cases" / builtin
            ) as path:
                return load_case(path, system=system)
        return load_case(args.case, system=system)
    except CaseError as error:
        raise _BadInput(str(error)) from None


def _load_ground_test(args):
    from .._studies.groundtest import check_ground_test_case

    case = _load(args, builtin="ground_test.toml")
    try:
        check_ground_test_case(case)
    except ValueError as error:
        raise _BadInput(str(error)) from None
    return case


def _check_outputs(files, *, inputs=(), plots=(), directories=()) -> None:
    """The command's output options checked before any work (`._outputs`):
    a problem is a one-line error, exit 2."""
    from .outputs import OutputError, check_outputs

    try:
        check_outputs(files, inputs=inputs, plots=plots, directories=directories)
    except OutputError as error:
        raise _BadInput(str(error)) from None


def _write_outputs(
    command: str, writers, directories: tuple[str, ...] = ("--report",)
) -> int:
    """Write the outputs after the result was printed: ``writers`` is a list of
    (option, path, function); a write that fails anyway (the disk filled up, a
    permission changed) is one line on stderr and exit status 1, the others are
    still written. Each output is written under a temporary name beside it and
    moved into place when complete (``directories``: options whose output is a
    folder of files, moved file by file), so an interrupted or failed write leaves
    no partial file."""
    status = 0
    for option, path, write in writers:
        if path is None:
            continue
        try:
            _write_in_place(Path(path), write, directory=option in directories)
        except OSError as error:
            reason = error.strerror or str(error)
            print(
                f"deployjax {command}: error: {option}: could not write {path!r}: {reason}",
                file=sys.stderr,
            )
            status = _EXIT_NO_RESULT
    return status


def _write_and_say(command: str, writers) -> int:
    """After a text result: write the outputs (`_write_outputs`) and, when all
    were written, say where ("plot written to out.png")."""
    sys.stdout.flush()
    status = _write_outputs(command, writers)
    if status == 0:
        for option, path, _ in writers:
            if path is not None:
                print(f"{option.lstrip('-')} written to {path}")
    return status


def _write_in_place(path: Path, write, directory: bool) -> None:
    """``write(temporary)`` then move the temporary into ``path``; the temporary is
    removed if anything (an error, Ctrl-C) interrupts."""
    import shutil
    import stat

    path = Path(os.path.realpath(path))  # through a link: its target is replaced
    try:
        mode = path.stat().st_mode
    except OSError:
        mode = None
    if mode is not None and not (
        stat.S_ISDIR(mode) if directory else stat.S_ISREG(mode)
    ):
        write(str(path))  # a device or a pipe (/dev/stdout, /dev/null): as it is
        return
    # The suffix is kept: matplotlib takes a plot's format from it.
    temporary = path.with_name(f".{path.name}.partial-{os.getpid()}{path.suffix}")
    try:
        if directory:
            temporary.mkdir()
        write(str(temporary))
        if not directory:
            os.replace(temporary, path)
            return
        path.mkdir(parents=True, exist_ok=True)
        for item in sorted(temporary.iterdir()):
            os.replace(item, path / item.name)
        temporary.rmdir()
    finally:
        if directory and temporary.is_dir():
            shutil.rmtree(temporary, ignore_errors=True)
        elif not directory and temporary.exists():
            temporary.unlink(missing_ok=True)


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


def _cmd_montecarlo(args) -> int:
    _check_outputs(
        {"--plot": args.plot, "--samples": args.samples},
        inputs=[args.case],
        plots=["--plot"],
    )
    case = _load(args, builtin="dispersed.toml")
    if not case.dispersions:
        raise _BadInput(
            f"{args.case}: the case has no [[dispersions]] (see the built-in "
            "deployjax/cases/dispersed.toml, the default of this command)"
        )
    # Every sample's values and results are kept for exact quantiles (twice, while
    # they are gathered): refuse a run whose results cannot fit in this machine.
    results = 4 + (case.snatch is not None)  # status, time, T_V, rate (snatch load)
    needed = 2 * 8 * (len(case.dispersions) + results) * args.n
    memory = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    if needed > 0.5 * memory:
        raise _BadInput(
            f"-n: {args.n} samples need about {needed / 2**30:.3g} GiB for their "
            f"results, more than half of this machine's {memory / 2**30:.3g} GiB"
        )
    if args.processes != 1 and "DEPLOYJAX_COORDINATOR" not in os.environ:
        from .._runtime.distributed import cpu_shares, run_local_processes

        try:
            cpu_shares(args.processes)
        except ValueError as error:
            raise _BadInput(f"--processes: {error}") from None
        return run_local_processes(args.argv, args.processes)
    from tqdm import tqdm

    from .._studies.montecarlo import monte_carlo

    bar = tqdm(total=args.n, desc="samples", unit="sample", disable=None, leave=False)
    try:
        result = monte_carlo(
            case,
            args.n,
            seed=args.seed,
            chunk_size=args.chunk_size,
            callback=lambda done, total: bar.update(done - bar.n),
        )
    finally:
        bar.close()
    import jax

    if jax.process_index() != 0:
        return 0  # under jax.distributed, process 0 reports the combined result

    def plot(path):
        from .._plot.deployment import plot_monte_carlo

        plot_monte_carlo(result, path)

    writers = [
        ("--samples", args.samples, result.write_csv),
        ("--plot", args.plot, plot),
    ]
    out = result.to_json()
    if args.json:
        print(json.dumps(out, allow_nan=False), flush=True)
        return _write_outputs(args.command, writers)
    print(f"case:      {case.name}")
    print(
        f"system:    {result.system}   samples: {result.samples}   seed: {result.seed}"
    )
    print("outcomes:  " + ", ".join(f"{k} {v}" for k, v in out["outcomes"].items()))
    print("failure probability (95 % Wilson interval):")
    if result.max_snatch_load is not None:
        print(f"  (snatch: snatch load above {result.max_snatch_load:.6g} N)")
    for mode, p in out["failure_probability"].items():
        lo, hi = p["ci95"]
        print(
            f"  {mode:<6} {p['estimate']:.4g}  [{lo:.4g}, {hi:.4g}]  "
            f"({p['failures']} of {result.samples})"
        )
    print(
        "quantiles         "
        + "".join(f"{k:>12}" for k in ("p01", "p05", "p50", "p95", "p99"))
        + "   of samples"
    )
    for name, q in out["quantiles"].items():
        cells = "".join(
            f"{v:>12.5g}" if v is not None else f"{'-':>12}" for v in q.values()
        )
        counted = out["quantile_samples"][name]
        which = "all" if counted == result.samples else f"{counted}"
        print(f"  {name:<16}{cells}   {which}")
    if out["quantile_samples"]["deployment_time"] < result.samples:
        which = (
            "deployment time and rate at the end"
            if result.snatch_load is None
            else "deployment time, rate at the end and snatch load"
        )
        print(f"  ({which}: over the samples that reached full stretch)")
    rate = out["simulation_rate"]
    print(
        f"simulation rate: {'-' if rate is None else f'{rate:.4g}'} samples/s "
        "(compilation excluded); "
        f"wall time {result.wall_time:.1f} s, of which compiling or loading the "
        f"simulation {result.compile_time:.1f} s"
    )
    return _write_and_say(args.command, writers)


def _cmd_sensitivities(args) -> int:
    case = _load(args)
    import math

    from .._engine.status import STATUS_NAMES
    from .._studies.sensitivity import (
        normalized_sensitivities,
        result_jacobian,
        sensitivity_outputs,
    )

    outputs, jacobian, code = result_jacobian(case)
    status = STATUS_NAMES[code]
    names = sensitivity_outputs(case)
    values = {name: outputs[name] for name in names}
    derivatives = {name: jacobian[name] for name in names}
    # Derivatives of a run that failed or never moved describe nothing.
    reason = None
    if status == "solver_failure":
        reason = "the ODE solver failed, so the run's results have no derivatives"
    elif outputs["deployment_time"] == 0.0:
        reason = "the run ended at t = 0 (the pack never moved): no derivatives"
    undefined = sorted(
        {
            p
            for name, by_path in derivatives.items()
            for p, d in by_path.items()
            if not math.isfinite(d) and math.isfinite(values[name])
        }
    )
    if args.json:
        print(
            json.dumps(
                {
                    "status": status,
                    "values": {k: _json_number(v) for k, v in values.items()},
                    "sensitivities": None
                    if reason
                    else {
                        name: {p: _json_number(d) for p, d in by_path.items()}
                        for name, by_path in derivatives.items()
                    },
                    "reason": reason,
                },
                allow_nan=False,
            )
        )
        return _EXIT_NO_RESULT if reason else 0
    print(f"case: {case.name}   system: {case.deployment.system}   status: {status}")
    print("values: " + ", ".join(f"{k} = {v:.6g}" for k, v in values.items()))
    if reason:
        print(f"no sensitivities: {reason}")
        return _EXIT_NO_RESULT
    if undefined:
        print(
            "undefined (the event's derivative does not exist, e.g. a grazing "
            "full stretch): " + ", ".join(undefined)
        )
    normalized = normalized_sensitivities(case, derivatives, values)
    print("normalized sensitivity (p/f) df/dp, largest first; raw df/dp in brackets")
    paths = sorted(
        derivatives[names[0]],
        key=lambda path: (
            -max(
                abs(normalized[n][path]) if math.isfinite(normalized[n][path]) else 0.0
                for n in names
            )
        ),
    )
    width = max(len(path) for path in paths)
    header = f"{'parameter':<{width}}" + "".join(f"  {n:>26}" for n in names)
    print(header)
    for path in paths:
        cells = "".join(
            f"  {normalized[n][path]:>+10.4f} [{derivatives[n][path]:>+12.4e}]"
            for n in names
        )
        print(f"{path:<{width}}{cells}")
    return 0


def _json_number(value: float) -> float | None:
    """A float for JSON: null where it is not finite (a value that does not
    exist)."""
    import math

    return value if math.isfinite(value) else None


#: flight-velocity's options: (option, attribute, what it is, unit, zero allowed).
_FLIGHT_VELOCITY_OPTIONS = (
    (
        "--ground-pack-weight",
        "ground_pack_weight",
        "pack weight in the ground test (W_p)_G",
        "N",
        False,
    ),
    (
        "--flight-pack-weight",
        "flight_pack_weight",
        "pack weight in flight (W_p)_F",
        "N",
        False,
    ),
    (
        "--vehicle-weight",
        "vehicle_weight",
        "vehicle weight W_v, without the pack",
        "N",
        False,
    ),
    (
        "--ground-velocity",
        "ground_velocity",
        "ejection velocity measured in the ground test (Delta v)_G",
        "m/s",
        False,
    ),
    (
        "--ground-pressure",
        "ground_pressure",
        "ambient pressure of the ground test (p_inf)_G",
        "Pa",
        True,
    ),
    (
        "--flight-pressure",
        "flight_pressure",
        "ambient pressure in flight (p_inf)_F",
        "Pa",
        True,
    ),
    ("--bore-area", "bore_area", "mortar cross-section A_M", "m^2", False),
    ("--stroke", "stroke", "mortar stroke L", "m", False),
)

#: Exit status of flight-velocity when the mortar cannot eject the pack in flight.
_EXIT_INFEASIBLE = 1


def _option_number(option: str, text: str, allow_zero: bool) -> float:
    """``text`` as a finite number, > 0 (or >= 0 with ``allow_zero``), else
    `_BadInput` naming ``option``."""
    import math

    try:
        value = float(text)
    except ValueError:
        raise _BadInput(f"{option}: expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise _BadInput(f"{option}: must be finite, got {text!r}")
    if allow_zero and value < 0.0:
        raise _BadInput(f"{option}: must be >= 0, got {text!r}")
    if not allow_zero and value <= 0.0:
        raise _BadInput(f"{option}: must be > 0, got {text!r}")
    return value


def _cmd_flight_velocity(args) -> int:
    import math

    values = {
        attribute: _option_number(option, getattr(args, attribute), allow_zero)
        for option, attribute, _, _, allow_zero in _FLIGHT_VELOCITY_OPTIONS
    }
    from .._model.relations import flight_ejection_feasible, flight_ejection_velocity

    too_large = _BadInput(
        "the options are too large: eq. (10) overflows (give the weights in N, "
        "the pressures in Pa, the bore area in m^2 and the stroke in m)"
    )
    try:
        feasible = bool(flight_ejection_feasible(**values))
        velocity = float(flight_ejection_velocity(**values))
    except (OverflowError, ZeroDivisionError):
        raise too_large from None
    if not math.isfinite(velocity):
        raise too_large
    if not feasible:
        print(
            f"deployjax {args.command}: infeasible: the mortar cannot eject the pack "
            "in flight (eq. 10: (Delta v)_G^2 + 2 [(p_inf)_G - (p_inf)_F] A_M L / "
            "(m_p)_G <= 0; the flight pressure exceeds the ground-test pressure by "
            "more than the ground-test energy per tube volume)",
            file=sys.stderr,
        )
        return _EXIT_INFEASIBLE
    if args.json:
        print(json.dumps({"flight_ejection_velocity": velocity}, allow_nan=False))
    else:
        print(f"flight ejection velocity: {velocity:.6g} m/s (eq. 10)")
    return 0


#: Highest --sample-rate of ground-test (Hz): a 20 s record is then 2 million
#: points (the sampled simulation holds a few hundred bytes per point).
_MAX_SAMPLE_RATE = 1e5


def _cmd_ground_test(args) -> int:
    _check_outputs(
        {"--plot": args.plot, "--csv": args.csv},
        inputs=[args.case],
        plots=["--plot"],
    )
    import math

    if not (
        math.isfinite(args.sample_rate) and 0 < args.sample_rate <= _MAX_SAMPLE_RATE
    ):
        raise _BadInput(
            f"--sample-rate: must be > 0 and <= {_MAX_SAMPLE_RATE:g} Hz, "
            f"got {args.sample_rate!r}"
        )
    case = _load_ground_test(args)
    import numpy as np

    from .._casefile.measurements import write_measurements
    from .._studies.groundtest import simulate_ground_test

    result = simulate_ground_test(case)
    out = _result_json(result)
    writers = []
    if args.csv:
        end = float(result.deployment_time)
        times = np.arange(0.0, end, 1.0 / args.sample_rate)
        samples = simulate_ground_test(case, sample_times=times).samples
        assert samples is not None  # requested by sample_times
        sampled = samples.state
        writers.append(
            (
                "--csv",
                args.csv,
                lambda path: write_measurements(
                    path, times, sampled[:, 0], sampled[:, 1]
                ),
            )
        )

    def plot(path):
        from .._plot.deployment import plot_deployment

        title = f"{case.name} - vertical ground test (eq. C1)"
        plot_deployment(result, case, path, title=title)

    writers.append(("--plot", args.plot, plot))
    if args.json:
        print(json.dumps(out, allow_nan=False), flush=True)
        return _write_outputs(args.command, writers)
    print(f"case:                 {case.name}")
    print(f"ground test with:     {case.deployment.system}")
    print(_status_line(result))
    print(f"deployment time:      {out['deployment_time']:.6f} s")
    print(f"deployed length:      {out['deployed_length']:.4f} m")
    print(f"rate at end:          {out['rate_at_end']:.4f} m/s")
    print(
        f"minimum line tension: {out['min_tension']:.3f} N at t = "
        f"{out['min_tension_time']:.6f} s"
    )
    return _write_and_say(args.command, writers)


def _cmd_fit(args) -> int:
    _check_outputs(
        {"--plot": args.plot},
        inputs=[args.case, args.measurements],
        plots=["--plot"],
    )
    case = _load_ground_test(args)
    from .._casefile.measurements import MeasurementError, read_measurements

    try:
        data = read_measurements(args.measurements)
    except MeasurementError as error:
        raise _BadInput(str(error)) from None
    from .._studies.groundtest import fit_resistance

    fit = fit_resistance(case, data["t"], data["x"], data.get("rate"))

    def plot(path):
        from .._plot.deployment import plot_fit

        plot_fit(fit, data["t"], data["x"], path, rate=data.get("rate"))

    writers = [("--plot", args.plot, plot)]
    if args.json:
        print(json.dumps(fit.to_json(), allow_nan=False), flush=True)
        return _write_outputs(args.command, writers)
    print(
        f"case: {case.name}   measurements: {args.measurements} ({fit.points} points)"
    )
    print("unfurling resistance, eq. (8), fitted by least squares (1-sigma errors):")
    width = max(len(s.name) for s in fit.sections)
    for s in fit.sections:
        print(
            f"  {s.name:<{width}}  F_fr = {s.friction:11.5g} +- {s.friction_std:.3g} N"
            f"   K = {s.pressure_parameter:11.5g} +- {s.pressure_parameter_std:.3g} s/m"
        )
    print(f"position residual RMS: {fit.residual_rms:.4g} m")
    if fit.rate_residual_rms is not None:
        print(f"rate residual RMS:     {fit.rate_residual_rms:.4g} m/s")
    if not fit.converged:
        print(f"warning: the fit did not converge in {fit.iterations} iterations")
    return _write_and_say(args.command, writers)


def _add_case_arguments(sub) -> None:
    """The arguments of every command that runs a case: CASE, --system, --json."""
    sub.add_argument(
        "case",
        nargs="?",
        metavar="CASE",
        help="TOML case file (default: the built-in default case)",
    )
    sub.add_argument(
        "--system",
        choices=sorted(SYSTEMS),
        help="run this extraction system instead of the case's deployment.system",
    )
    sub.add_argument("--json", action="store_true", help="print JSON on stdout")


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


def _add_sensitivities(commands) -> None:
    """The ``sensitivities`` command."""
    sens = commands.add_parser(
        "sensitivities",
        help="derivatives of the results with respect to every case parameter",
        description=(
            "d(deployment_time, rate_at_end, min_tension)/d(parameter) (with a "
            "[snatch] table also of line_stretch_time, line_stretch_load and "
            "snatch_load) for every numeric parameter the simulation reads, by "
            "automatic differentiation through the simulation."
        ),
    )
    _add_case_arguments(sens)
    sens.set_defaults(func=_cmd_sensitivities)


def _add_flight_velocity(commands) -> None:
    """The ``flight-velocity`` command."""
    flight = commands.add_parser(
        "flight-velocity",
        help="flight ejection velocity of a mortar from a ground test (eq. 10)",
        description=(
            "The ejection velocity (Delta v)_F a mortar gives in flight, relative to "
            "the vehicle, predicted from a vertical ground test by eq. (10) (= D6) of "
            "TN D-5619. Weights are Earth weights (mass = weight / 9.80665 m/s^2)."
        ),
        epilog=(
            "Exit status: 0 on success; 2 for a bad option value (one line on "
            "stderr naming the option); 1 when the mortar cannot eject the pack in "
            "flight (the braces of eq. 10 are <= 0: the flight ambient pressure is "
            "too high), with a one-line message on stderr and nothing on stdout."
        ),
    )
    for option, _, what, unit, allow_zero in _FLIGHT_VELOCITY_OPTIONS:
        flight.add_argument(
            option,
            required=True,
            metavar=unit.upper().replace("^", ""),
            help=f"{what} ({unit}; finite, {'>= 0' if allow_zero else '> 0'})",
        )
    flight.add_argument("--json", action="store_true", help="print JSON on stdout")
    flight.set_defaults(func=_cmd_flight_velocity)


def _add_ground_test(commands) -> None:
    """The ``ground-test`` command."""
    ground = commands.add_parser(
        "ground-test",
        help="simulate the vertical ground test of appendix C (eq. C1)",
        description=(
            "Simulate the report's vertical ground test (appendix C, eq. C1): the "
            "vehicle held fixed, the pack shot straight up by the case's mortar or "
            "rocket against gravity, bag and rocket drag from the bag's own speed. "
            "The case's atmosphere and gravity are the test site's. Without CASE, "
            "the built-in ground-test case."
        ),
    )
    ground.add_argument(
        "case",
        nargs="?",
        metavar="CASE",
        help="TOML case file (default: the built-in ground-test case)",
    )
    ground.add_argument("--json", action="store_true", help="print JSON on stdout")
    ground.add_argument(
        "--plot", metavar="FILE", help="write distance, rate and tension vs time"
    )
    ground.add_argument(
        "--csv",
        metavar="FILE",
        help="write the motion as CSV (header t,x,rate), the format `fit` reads",
    )
    ground.add_argument(
        "--sample-rate",
        type=float,
        default=1000.0,
        metavar="HZ",
        help="sampling rate of the --csv file (default 1000 Hz)",
    )
    ground.set_defaults(func=_cmd_ground_test)


def _add_fit(commands) -> None:
    """The ``fit`` command."""
    fit = commands.add_parser(
        "fit",
        help="fit the unfurling resistance F_fr, K to a measured ground test",
        description=(
            "Least-squares fit of the bag friction F_fr and pressure parameter K "
            "(eq. 8) of every section the data cover, to a measured vertical ground "
            "test, by differentiating the ground-test simulation; standard errors "
            "from the Jacobian. The case describes the test; its section values are "
            "the starting guesses."
        ),
    )
    fit.add_argument("case", metavar="CASE", help="TOML case file describing the test")
    fit.add_argument(
        "measurements",
        metavar="MEASUREMENTS.csv",
        help="CSV with a header and columns t (s), x (m) and optionally rate (m/s)",
    )
    fit.add_argument("--json", action="store_true", help="print JSON on stdout")
    fit.add_argument(
        "--plot", metavar="FILE", help="write measured vs fitted motion and residuals"
    )
    fit.set_defaults(func=_cmd_fit)


def _add_montecarlo(commands) -> None:
    """The ``montecarlo`` command."""
    montecarlo = commands.add_parser(
        "montecarlo",
        help="Monte-Carlo failure probabilities under the case's dispersions",
        description=(
            "Draw N samples of the case's [[dispersions]] (sample i depends only on "
            "the seed and i), simulate them in vmapped chunks sharded over the local "
            "devices, and report outcome counts, failure probabilities (slack lines, "
            "stall, late full stretch) with 95 %% Wilson intervals, quantiles and the "
            "worst samples. Without CASE: the built-in dispersed default case."
        ),
        epilog=(
            "Several processes (one per host or GPU, jax.distributed): run the same "
            "command in each with DEPLOYJAX_COORDINATOR=host:port (process 0's), "
            "DEPLOYJAX_NUM_PROCESSES=N and DEPLOYJAX_PROCESS_ID=i set; each simulates "
            "its share of the chunks and process 0 prints the combined result."
        ),
    )
    _add_case_arguments(montecarlo)
    montecarlo.add_argument(
        "-n",
        type=integer_option(1, 10**12),
        default=10000,
        help="samples (default 10000; refused if their results do not fit in memory)",
    )
    montecarlo.add_argument(
        "--seed",
        type=integer_option(0, MAX_SEED),
        default=0,
        help="random seed, 0 to 2^63 - 1 (default 0)",
    )
    montecarlo.add_argument(
        "--chunk-size",
        type=integer_option(1, 2**16),
        default=1024,
        help="samples per compiled batch, 1 to 65536 (default 1024)",
    )
    montecarlo.add_argument("--plot", metavar="FILE", help="write histograms")
    montecarlo.add_argument(
        "--samples", metavar="FILE.csv", help="write one CSV row per sample"
    )
    montecarlo.add_argument(
        "--processes",
        type=int,
        default=1,
        metavar="P",
        help=(
            "run as P processes on this machine (jax.distributed), each pinned to "
            "its share of the CPUs; faster on a CPU for large N, each process "
            "compiles on its own (default 1)"
        ),
    )
    montecarlo.set_defaults(func=_cmd_montecarlo)


def _parser() -> argparse.ArgumentParser:
    from .. import __version__

    parser = argparse.ArgumentParser(
        prog="deployjax",
        description=(
            "Differentiable analysis of parachute deployment by mortar, drogue or "
            "rocket (NASA TN D-5619)."
        ),
    )
    parser.add_argument(
        "--version", action="version", version=f"deployjax {__version__}"
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    for add in (
        _add_simulate,
        _add_sensitivities,
        _add_flight_velocity,
        _add_ground_test,
        _add_fit,
        _add_montecarlo,
    ):
        add(commands)
    _add_plugin_commands(commands, _add_case_arguments)
    return parser


class PluginContext:
    """What a plugin's ``register(commands, context)`` gets from the command line:
    ``add_case_arguments(parser)`` adds ``CASE``, ``--system`` and ``--json``;
    ``load_case(args)`` loads the case those name (a bad case exits 2);
    ``BadInput`` is the exception to raise for a one-line user error (exit 2);
    ``integer_option(low, high)`` is an argparse type for a bounded integer and
    ``max_seed`` the largest seed;
    ``check_outputs(files, inputs=..., plots=..., directories=...)`` checks output
    options before the work (a problem exits 2) and ``write_outputs(command,
    writers)`` writes them after the result is printed (a failure is one line and
    exit 1)."""

    def __init__(self, add_case_arguments):
        self.add_case_arguments = add_case_arguments
        self.load_case = _load
        self.BadInput = _BadInput
        self.integer_option = integer_option
        self.max_seed = MAX_SEED
        self.check_outputs = _check_outputs
        self.write_outputs = _write_outputs


def _add_plugin_commands(commands, add_case_arguments) -> None:
    """Subcommands registered by other packages under the ``deployjax.commands``
    entry-point group (e.g. ``optimize``'s ``minimum``). deployjax does not import
    them itself."""
    from importlib.metadata import entry_points

    context = PluginContext(add_case_arguments)
    for entry_point in entry_points(group="deployjax.commands"):
        entry_point.load()(commands, context)


def _one_line_warning(command: str):
    """``warnings.showwarning`` for the command line: deployjax's own warnings as
    one line on stderr (once, from process 0 of a multi-process run); others as
    Python shows them."""
    default = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        from .._runtime.cache import DAMAGED_ENTRY_WARNING
        from .._studies.montecarlo import DispersionWarning

        if str(message).startswith(DAMAGED_ENTRY_WARNING):
            message = (
                "a damaged entry of the compilation cache was removed and is being "
                f"rebuilt ({str(message).splitlines()[0][:200]})"
            )
        elif not issubclass(category, DispersionWarning):
            return default(message, category, filename, lineno, file, line)
        import jax

        if jax.process_index() == 0:
            print(f"deployjax {command}: warning: {message}", file=sys.stderr)

    return show


#: Exit status of a command interrupted by Ctrl-C (128 + SIGINT, as shells report).
_EXIT_INTERRUPTED = 130


def _deliver_swallowed_interrupts(previous):
    """An ``unraisablehook`` for the run of a command: a Ctrl-C that Python raised
    inside a callback it cannot propagate from (JAX's garbage-collection callback)
    is only reported as "Exception ignored", and the command would go on. Such an
    interrupt is sent again a moment later, outside the callback, so that it
    reaches `main` as the one-line interruption; anything else goes to
    ``previous``."""
    import signal
    import threading

    def hook(unraisable):
        if unraisable.exc_type is not None and issubclass(
            unraisable.exc_type, KeyboardInterrupt
        ):
            again = threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGINT))
            again.daemon = True
            again.start()
            return
        previous(unraisable)

    return hook


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``deployjax`` console script."""
    command = "deployjax"
    previous_hook = sys.unraisablehook
    sys.unraisablehook = _deliver_swallowed_interrupts(previous_hook)
    try:
        parser = _parser()
        args = parser.parse_args(argv)
        command = f"deployjax {args.command}"
        args.argv = list(sys.argv[1:] if argv is None else argv)
        from .._runtime.distributed import initialize_distributed

        try:
            initialize_distributed()  # a DEPLOYJAX_* job: before any JAX work
        except ValueError as error:
            raise _BadInput(f"environment: {error}") from None
        from .._runtime.cache import enable_compilation_cache

        enable_compilation_cache()
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning(args.command)
            return args.func(args)
    except KeyboardInterrupt:  # Ctrl-C: one line; no output was left half written
        print(f"\n{command}: interrupted", file=sys.stderr)
        return _EXIT_INTERRUPTED
    except BrokenPipeError:  # e.g. `deployjax sensitivities | head`
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except _BadInput as error:
        print(f"{command}: error: {error}", file=sys.stderr)
        return _EXIT_BAD_INPUT
    finally:
        sys.unraisablehook = previous_hook


if __name__ == "__main__":
    sys.exit(main())
