"""What the command line says on stderr while it works, so that a first run is never
silent: a line when a program starts compiling (a first run of a case of that
structure) and one when it is ready, with the time it took. A warm run, which loads
its programs from the store, says nothing."""

import sys


def compile_notice(label: str, seconds: float | None, kept: bool) -> None:
    """The store's compile listener (`deployjax._runtime.monitoring`): one line on
    stderr when ``label``'s program starts compiling and one when it is ready."""
    import jax

    if jax.process_index() != 0:  # once for a multi-process run
        return
    if seconds is None:
        why = (
            "the first run with this structure of case; kept for the next runs"
            if kept
            else "kept in memory for this run only"
        )
        say(f"compiling {label} ({why}) ...")
    else:
        say(f"{label} compiled in {seconds:.1f} s")


def say(text: str) -> None:
    """One line on stderr, above any progress bar on the terminal."""
    line = f"deployjax: {text}"
    if "tqdm" in sys.modules:
        from tqdm import tqdm

        tqdm.write(line, file=sys.stderr)
    else:
        print(line, file=sys.stderr, flush=True)


class LineProgress:
    """Progress as plain lines on stderr, for a log file or a pipe (where a
    progress bar is off): one at the start, one at each further quarter of the
    work, one at the end with the time it took. The interface of the tqdm bar it
    replaces: ``update(n)``, ``n``, ``close()``."""

    def __init__(self, total: int, description: str, unit: str):
        import time

        self.total, self.description, self.unit = total, description, unit
        self.n = 0
        self._started = time.perf_counter()
        self._quarter = 0
        say(f"{description}: {total} {unit}s ...")

    def update(self, count: int) -> None:
        self.n += count
        quarter = 4 * self.n // max(self.total, 1)
        if 0 < quarter < 4 and quarter > self._quarter:
            self._quarter = quarter
            say(f"{self.description}: {self.n} of {self.total} {self.unit}s")

    def close(self) -> None:
        import time

        if self.n >= self.total:
            seconds = time.perf_counter() - self._started
            say(f"{self.description}: {self.total} {self.unit}s in {seconds:.1f} s")


def progress(total: int, description: str, unit: str):
    """A tqdm bar on stderr when it is a terminal, else `LineProgress`."""
    if sys.stderr.isatty():
        from tqdm import tqdm

        return tqdm(total=total, desc=description, unit=unit, leave=False)
    return LineProgress(total, description, unit)
