"""``deployjax ground-test`` and ``deployjax fit``: the vertical ground test of appendix C and the fit of the unfurling resistance to its record."""

import math

from .common import (
    _BadInput,
    _check_outputs,
    _load_ground_test,
    _write_and_say,
    _write_outputs,
    json_text,
)

#: Highest --sample-rate of ground-test (Hz): a 20 s record is then 2 million
#: points (the sampled simulation holds a few hundred bytes per point).
_MAX_SAMPLE_RATE = 1e5


def _cmd_ground_test(args) -> int:
    _check_outputs(
        {"--plot": args.plot, "--csv": args.csv},
        inputs=[args.case],
        plots=["--plot"],
    )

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
        print(json_text(result.to_json()), flush=True)
        return _write_outputs(args.command, writers)
    print(result.text(case, ground_test=True))
    return _write_and_say(args.command, writers)


def _cmd_fit(args) -> int:
    _check_outputs(
        {"--plot": args.plot},
        inputs=[args.case, args.measurements],
        plots=["--plot"],
    )
    case = _load_ground_test(args)
    from .._casefile.errors import CaseError
    from .._casefile.measurements import MeasurementError, read_measurements
    from .._studies.fit import fit_resistance

    try:
        data = read_measurements(args.measurements)
        fit = fit_resistance(case, data["t"], data["x"], data.get("rate"))
    except CaseError as error:  # a starting guess the fit cannot start from
        raise _BadInput(f"{args.case}: {error}") from None
    except MeasurementError as error:  # the file, or its points against the case
        raise _BadInput(
            str(error).replace("measurements: ", f"{args.measurements}: ", 1)
            if str(error).startswith("measurements: ")
            else str(error)
        ) from None

    def plot(path):
        from .._plot.deployment import plot_fit

        plot_fit(fit, data["t"], data["x"], path, rate=data.get("rate"))

    writers = [("--plot", args.plot, plot)]
    if args.json:
        print(json_text(fit.to_json()), flush=True)
        return _write_outputs(args.command, writers)
    print(fit.text(case.name, args.measurements))
    return _write_and_say(args.command, writers)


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
