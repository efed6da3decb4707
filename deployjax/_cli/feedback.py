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
