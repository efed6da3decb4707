"""Reading an input file (a case file, a ground-test record) as text: only a regular
file, or ``-`` for standard input, and never more than `MAX_INPUT_BYTES`.

One reader for every input, so that no input can hang a command or fill memory: a
device (``/dev/zero``), a FIFO or a socket never ends, and a file of gigabytes is
no case file."""

from __future__ import annotations

import os
import stat
import sys

__all__ = ["MAX_INPUT_BYTES", "InputFileError", "read_input_text"]

#: The largest input read (bytes): far above any case file or measurement record
#: (the built-in cases are a few kB; a record of 100,000 rows is about 3 MB).
MAX_INPUT_BYTES = 16 * 2**20


class InputFileError(ValueError):
    """An input that cannot be read as text; the message says why (without the
    file's name: the caller's error puts it in front)."""


def read_input_text(path: str | os.PathLike, *, what: str = "file") -> str:
    """The UTF-8 text of ``path``: a regular file, or ``-`` for standard input.

    Args:
        path: the file, or ``"-"``: standard input (read to its end).
        what: what the file is, for the messages ("case file").

    Raises:
        InputFileError: no such file; a directory, a device, a FIFO or a socket; more
            than `MAX_INPUT_BYTES`; not UTF-8; or another error of the system.
    """
    name = os.fspath(path)
    try:
        if name == "-":
            data = sys.stdin.buffer.read(MAX_INPUT_BYTES + 1)
        else:
            mode = os.stat(name).st_mode
            if stat.S_ISDIR(mode):
                raise InputFileError(f"is a directory, not a {what}")
            if not stat.S_ISREG(mode):
                raise InputFileError(
                    f"is not a regular file (a device, a pipe or a socket); give a "
                    f"{what}, or - to read standard input"
                )
            with open(name, "rb") as handle:
                data = handle.read(MAX_INPUT_BYTES + 1)
    except FileNotFoundError:
        raise InputFileError(f"no such {what}") from None
    except InputFileError:
        raise
    except OSError as error:
        raise InputFileError(
            f"cannot read the {what}: {error.strerror or error}"
        ) from None
    if len(data) > MAX_INPUT_BYTES:
        raise InputFileError(
            f"larger than {MAX_INPUT_BYTES // 2**20} MiB: not a {what} deployjax reads"
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise InputFileError(f"not a UTF-8 text file ({error})") from None
