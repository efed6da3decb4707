"""The files a command writes, checked before any work starts.

A command's output options (``--plot``, ``--csv``, ``--samples``, ``--report``) are
checked up front, so that a run of minutes never ends in a write that could not
succeed: the place must exist and be writable, a file must not be a directory (and
a directory not a file), a plot's suffix must be a format matplotlib writes, and no
output may be one of the command's inputs (the case file, a measurement file) or
another of its outputs, also when named through another path or a link. Nothing is
written into deployjax's own folder (the built-in case files a command reads when no
CASE is given are there), and no output is the file that the command's standard
output or error was redirected to (the printed result would be replaced).
"""

from __future__ import annotations

import os
import stat
from collections.abc import Iterable, Mapping
from pathlib import Path

__all__ = ["OutputError", "check_outputs", "plot_formats"]


class OutputError(ValueError):
    """An output option that cannot be written: the message names the option."""


def plot_formats() -> tuple[str, ...]:
    """The file suffixes matplotlib writes (``png``, ``pdf``, ``svg``, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return tuple(sorted(FigureCanvasBase.get_supported_filetypes()))


def _identity(path: Path) -> tuple:
    """What makes two names the same file: the device and inode when it exists,
    else the resolved path (links followed)."""
    try:
        status = path.stat()
        return ("file", status.st_dev, status.st_ino)
    except OSError:
        return ("name", str(path.resolve()))


#: deployjax's own folder (its modules and built-in case files): never an output.
PACKAGE_DIRECTORY = Path(__file__).resolve().parents[1]


def _check_not_read_or_printed(option: str, name: str, path: Path) -> None:
    """Refuse an output in deployjax's folder or onto a redirected stdout/stderr."""
    resolved = Path(os.path.realpath(path))
    if resolved == PACKAGE_DIRECTORY or PACKAGE_DIRECTORY in resolved.parents:
        raise OutputError(
            f"{option}: {name!r} is inside the deployjax package "
            f"({str(PACKAGE_DIRECTORY)!r}, its built-in case files); choose another "
            "file"
        )
    identity = _identity(path)
    for stream, descriptor in (("output", 1), ("error", 2)):
        try:
            status = os.fstat(descriptor)
        except OSError:
            continue
        if stat.S_ISREG(status.st_mode) and identity == (
            "file",
            status.st_dev,
            status.st_ino,
        ):
            raise OutputError(
                f"{option}: {name!r} is the file this command's standard {stream} is "
                "redirected to; writing it would replace what is printed there. "
                "Choose another file"
            )


def _check_place(option: str, path: Path, directory: bool) -> None:
    if directory:
        if path.exists() and not path.is_dir():
            raise OutputError(f"{option}: {str(path)!r} exists and is not a directory")
        target = path if path.exists() else path.parent
    else:
        if path.is_dir():
            raise OutputError(f"{option}: {str(path)!r} is a directory, not a file")
        target = path.parent
    target = target if str(target) else Path(".")
    if not target.is_dir():
        raise OutputError(f"{option}: directory {str(target)!r} does not exist")
    if not os.access(target, os.W_OK | os.X_OK):
        raise OutputError(f"{option}: directory {str(target)!r} is not writable")
    if not directory and path.exists() and not os.access(path, os.W_OK):
        raise OutputError(f"{option}: {str(path)!r} is not writable")


def check_outputs(
    files: Mapping[str, str | None],
    *,
    inputs: Iterable[str | os.PathLike | None] = (),
    plots: Iterable[str] = (),
    directories: Iterable[str] = (),
) -> None:
    """Check a command's outputs before it runs.

    Args:
        files: option -> path of every output the command was asked for (``None``
            where the option was not given).
        inputs: the files the command reads; an output may not be one of them.
        plots: the options among ``files`` that are plots (their suffix must be a
            format matplotlib writes).
        directories: the options among ``files`` that name a directory to write
            into (it may not exist yet).

    Raises:
        OutputError: naming the option and the problem.
    """
    plots, directories = set(plots), set(directories)
    read = {}
    for path in inputs:
        if path is not None:
            read[_identity(Path(path))] = str(path)
    written: dict[tuple, str] = {}
    for option, name in files.items():
        if name is None:
            continue
        if not str(name).strip():
            raise OutputError(f"{option}: an empty file name; give a file to write")
        path = Path(name)
        identity = _identity(path)
        if identity in read:
            raise OutputError(
                f"{option}: {name!r} is an input of this command ({read[identity]!r}); "
                "choose another file"
            )
        if identity in written:
            raise OutputError(f"{option}: {name!r} is also {written[identity]}'s file")
        written[identity] = option
        _check_not_read_or_printed(option, name, path)
        _check_place(option, path, option in directories)
        if option in plots:
            suffix = path.suffix.lower().lstrip(".")
            formats = plot_formats()
            if suffix not in formats:
                what = repr(suffix) if suffix else "a file without a suffix"
                raise OutputError(
                    f"{option}: cannot write a plot as {what} ({str(path)!r}); "
                    f"formats: {', '.join(formats)}"
                )
