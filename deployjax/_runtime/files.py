"""The store's files: one compile at a time per program across processes (a lock file), and writes that a reader never sees half done."""

from __future__ import annotations

import os
from pathlib import Path

#: Longest wait (s) for another process's lock on a program (`_compile_lock`): a
#: holder stopped for longer (suspended, in a debugger) is not waited for.
LOCK_WAIT = 600.0


def _compile_lock(path: Path, wait: float | None = None) -> int | None:
    """Wait for, then hold, an exclusive lock on ``path`` (a program's lock file in
    the store) while this process traces and compiles that program: another
    process that needs the same program meanwhile (commands run side by side, the
    test suite's workers) waits for it to be stored and loads it instead of
    compiling it a second time. A lock (``fcntl.flock``) ends with its process,
    however that ends. Returns the open file, for `_unlock`; None where there are
    no such locks, the folder cannot be written or the lock was not free within
    ``wait`` seconds (default `LOCK_WAIT`): the program is then compiled without
    one."""
    import time

    try:
        import fcntl

        path.parent.mkdir(parents=True, exist_ok=True)
        descriptor = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except (ImportError, OSError):
        return None
    deadline = time.monotonic() + (LOCK_WAIT if wait is None else wait)
    try:
        while True:
            try:
                fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return descriptor
            except BlockingIOError:  # held by another process
                if time.monotonic() > deadline:
                    break
                time.sleep(0.05)
    except OSError:  # a file system without locks
        pass
    except BaseException:  # Ctrl-C while waiting
        os.close(descriptor)
        raise
    os.close(descriptor)
    return None


def _unlock(descriptor: int | None) -> None:
    """Release a `_compile_lock` (closing its file releases it)."""
    if descriptor is not None:
        os.close(descriptor)


def _write(path: Path, payload: bytes) -> None:
    """Write ``payload`` atomically (a reader never sees half a file); failures are
    ignored (the next process traces the program again)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        temporary.write_bytes(payload)
        os.replace(temporary, path)
    except OSError:
        pass
