"""``deployjax montecarlo``: a Monte-Carlo run of the case's dispersions."""

import os

from .common import (
    MAX_SEED,
    _add_case_arguments,
    _BadInput,
    _check_outputs,
    _load,
    _write_and_say,
    _write_outputs,
    integer_option,
    json_text,
)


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
    from .._studies.montecarlo import monte_carlo
    from .feedback import progress

    bar = progress(args.n, "Monte Carlo", "sample")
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
        print(json_text(out), flush=True)
        return _write_outputs(args.command, writers)
    print(result.text(case.name))
    return _write_and_say(args.command, writers)


def _add_montecarlo(commands) -> None:
    """The ``montecarlo`` command."""
    montecarlo = commands.add_parser(
        "montecarlo",
        help="Monte-Carlo failure probabilities under the case's dispersions",
        description=(
            "Draw N samples of the case's [[dispersions]] (sample i depends only on "
            "the seed and i), simulate them in vmapped chunks sharded over the local "
            "devices, and report outcome counts, failure probabilities (slack lines, "
            "stall, late full stretch) with 95 % Wilson intervals, quantiles and the "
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
