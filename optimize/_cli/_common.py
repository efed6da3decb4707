"""What the ``optimize``, ``trade`` and ``minimum`` commands share: the robust
design options, progress bars and JSON output."""

import contextlib
import sys

from .._chance import MAX_DRAWS, MAX_VERIFICATION_SAMPLES


def _probability(text: str) -> float:
    import argparse

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not 0.0 < value < 1.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 1), got {value}")
    return value


def chance(args):
    """The ChanceConstraint of --failure-probability and its options, or None."""
    if args.failure_probability is None:
        return None
    from .._chance import ChanceConstraint

    return ChanceConstraint(
        args.failure_probability,
        draws=args.draws,
        seed=args.seed,
        verification_samples=args.verification_samples,
    )


def load(args, context):
    """The case (without CASE and with --failure-probability: the built-in dispersed
    default case)."""
    if args.failure_probability is not None:
        return context.load_case(args, builtin="dispersed.toml")
    return context.load_case(args)


def bar(description: str, unit: str, total: int | None = None):
    """A tqdm progress bar on stderr, off when stderr is not a terminal."""
    from tqdm import tqdm

    return tqdm(
        total=total,
        desc=description,
        unit=unit,
        leave=False,
        disable=None,
        file=sys.stderr,
    )


class Progress:
    """tqdm progress bars on stderr; when stderr is not a terminal (a log file, a
    pipe), plain lines instead through ``say``: one when a system's optimization
    starts, one when it ends, with its iterations and weight."""

    def __init__(self, total: int, say=None):
        self.total = total
        self.bars: dict = {}
        self.say = say if say is not None and not sys.stderr.isatty() else None
        self.current: list = []  # [system, iterations, last iteration]

    def _line(self, system: str, iteration) -> None:
        if not self.current or self.current[0] != system:
            self._finish()
            assert self.say is not None
            self.say(f"optimizing {system} ...")
            self.current = [system, 0, None]
        self.current[1] += 1
        self.current[2] = iteration

    def _finish(self) -> None:
        if self.current and self.say is not None:
            system, iterations, last = self.current
            self.say(
                f"{system}: {iterations} iterations, weight {last.objective:.4g} N"
            )
        self.current = []

    def __call__(self, system: str, iteration) -> None:
        if self.say is not None:
            self._line(system, iteration)
            return
        if system not in self.bars:
            self.bars[system] = bar(f"optimizing {system}", "it", self.total)
        progress = self.bars[system]
        progress.update(1)
        progress.set_postfix(
            weight=f"{iteration.objective:.4g} N",
            violation=f"{iteration.violation:.1e}",
            refresh=False,
        )

    def verification(self, system: str, done: int, total: int) -> None:
        """A robust design's verifying Monte-Carlo run: samples done of total (a
        new bar for each run)."""
        if self.say is not None:
            if done == total:
                self.say(f"verified {system}: {total} samples")
            return
        key = f"verify {system}"
        progress = self.bars.get(key)
        if progress is None or progress.total != total or done < progress.n:
            if progress is not None:
                progress.close()
            self.bars[key] = bar(f"verifying {system}", "sample", total)
        progress = self.bars[key]
        progress.update(done - progress.n)

    def close(self) -> None:
        self._finish()
        for progress in self.bars.values():
            progress.close()


@contextlib.contextmanager
def optimizing(args, context):
    """`Progress` bars for the optimizations of a command (closed at the end); a
    ``ValueError`` of the work is bad input (exit status 2)."""
    progress = Progress(args.max_iterations, getattr(context, "say", None))
    try:
        yield progress
    except ValueError as error:
        raise context.BadInput(str(error)) from None
    finally:
        progress.close()


def print_json(value, args, context, writers) -> int:
    """Print ``value`` as JSON on stdout, then write the output files."""
    print(context.json_text(value), flush=True)
    return context.write_outputs(args.command, writers)


def add_max_iterations(parser, context) -> None:
    parser.add_argument(
        "--max-iterations",
        type=context.integer_option(1, 10**6),
        default=400,
        help="most optimizer iterations per system (default 400)",
    )


def add_robust(parser, context) -> None:
    group = parser.add_argument_group(
        "robust design",
        "with --failure-probability the constraints are the failure probability "
        "under the case's [[dispersions]] (without CASE: the built-in dispersed "
        "default case) and the nominal reaction load",
    )
    group.add_argument(
        "--failure-probability",
        type=_probability,
        metavar="P",
        help="the largest allowed probability of slack lines, stall or lateness",
    )
    group.add_argument(
        "--draws",
        type=context.integer_option(1, MAX_DRAWS),
        metavar="N",
        help=f"fixed draws of the smoothed surrogate, at most {MAX_DRAWS} "
        "(default max(512, 10/P))",
    )
    group.add_argument(
        "--seed",
        type=context.integer_option(0, context.max_seed),
        default=0,
        help="seed of the draws, 0 to 2^63 - 1 (default 0)",
    )
    group.add_argument(
        "--verification-samples",
        type=context.integer_option(1, MAX_VERIFICATION_SAMPLES),
        metavar="M",
        help="samples of the independent verification (default about 200/P)",
    )
