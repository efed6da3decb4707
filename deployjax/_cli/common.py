"""What every command shares: exit statuses, the one-line user error, loading the case, integer and number options, checking and writing the output files."""

import argparse
import math
import os
import sys
from pathlib import Path

#: The extraction systems' names (deployjax.SYSTEMS' keys, checked by
#: tests/test_cli.py): plain strings, so that the parser is built without JAX.
SYSTEM_NAMES = ("drogue", "mortar", "rocket")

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
    """The command's output options checked before any work (`deployjax._cli.outputs`):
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


#: Why a number of a JSON output is null (``"non_finite"``'s reason).
NON_FINITE_REASON = (
    "not a finite number (printed as null): the model overflowed, or the quantity "
    "is undefined for this run; a value of the case far outside its physical range "
    "is the usual cause"
)


def _finite(value, path: str, found: list[str]):
    if isinstance(value, dict):
        return {
            k: _finite(v, f"{path}.{k}" if path else str(k), found)
            for k, v in value.items()
        }
    if isinstance(value, list | tuple):
        return [_finite(v, f"{path}[{i}]", found) for i, v in enumerate(value)]
    if isinstance(value, float) and not math.isfinite(value):
        found.append(path)
        return None
    return value


def json_text(document, *, indent: int | None = None, warn: bool = True) -> str:
    """``document`` as strict JSON (RFC 8259 has no NaN or infinity): every
    non-finite number is null, and a dict document lists where under
    ``"non_finite": {"keys": [...], "reason": ...}``; with ``warn``, a warning
    naming them goes to stderr (once per result: a second copy of the same
    document, a report file, passes ``warn=False``)."""
    import json

    found: list[str] = []
    clean = _finite(document, "", found)
    if found and isinstance(clean, dict):
        clean["non_finite"] = {"keys": found, "reason": NON_FINITE_REASON}
    if found and warn:
        shown = ", ".join(found[:8]) + (", ..." if len(found) > 8 else "")
        print(f"deployjax: warning: {shown}: {NON_FINITE_REASON}", file=sys.stderr)
    return json.dumps(clean, allow_nan=False, indent=indent)


#: Exit status of flight-velocity when the mortar cannot eject the pack in flight.
_EXIT_INFEASIBLE = 1


def _option_number(option: str, text: str, allow_zero: bool) -> float:
    """``text`` as a finite number, > 0 (or >= 0 with ``allow_zero``), else
    `_BadInput` naming ``option``."""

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


def system_list(text: str) -> tuple[str, ...]:
    """An argparse type: a comma-separated list of extraction systems."""
    import argparse

    names = tuple(name.strip() for name in text.split(","))
    unknown = [name for name in names if name not in SYSTEM_NAMES]
    if unknown or not names:
        raise argparse.ArgumentTypeError(
            f"unknown system {unknown[0]!r}; systems: {', '.join(SYSTEM_NAMES)}"
        )
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"a system named twice in {text!r}")
    return names


def _add_case_arguments(sub, system: bool = True) -> None:
    """The arguments of every command that runs a case: CASE, --system (unless
    ``system`` is False: a command that runs every system), --json."""
    sub.add_argument(
        "case",
        nargs="?",
        metavar="CASE",
        help="TOML case file (default: the built-in default case)",
    )
    if system:
        sub.add_argument(
            "--system",
            choices=SYSTEM_NAMES,
            help="run this extraction system instead of the case's deployment.system",
        )
    sub.add_argument("--json", action="store_true", help="print JSON on stdout")
