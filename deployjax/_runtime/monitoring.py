"""Counts of what the store did in this process (loaded, stored, traced), its
notices of the programs it compiles, and the hits of JAX's persistent compilation
cache in this thread."""

from __future__ import annotations

import threading
from collections.abc import Callable

import jax

_statistics = {"loaded": 0, "stored": 0, "traced": 0}
_lock = threading.Lock()


def store_statistics() -> dict[str, int]:
    """How this process's stored functions got their executables so far:
    ``loaded`` from the store, ``stored`` (traced, compiled and written), ``traced``
    without the store (it was off, or the call or the program could not use it)."""
    return dict(_statistics)


def _count(what: str) -> None:
    with _lock:
        _statistics[what] += 1


#: Called as ``listener(label, seconds, kept)`` when a stored function starts
#: tracing and compiling a program (``seconds`` None) and when the program is ready
#: (``seconds``: how long it took); ``kept``: whether it is being stored for later
#: processes. The command line prints them (a library call prints nothing).
CompileListener = Callable[[str, "float | None", bool], None]
_compile_listeners: list[CompileListener] = []


def add_compile_listener(listener: CompileListener) -> Callable[[], None]:
    """Call ``listener`` on each program the store compiles; returns the function
    that removes it."""
    with _lock:
        _compile_listeners.append(listener)

    def remove() -> None:
        with _lock:
            if listener in _compile_listeners:
                _compile_listeners.remove(listener)

    return remove


def _announce(label: str, seconds: float | None, kept: bool) -> None:
    """Tell the listeners; a listener's failure never fails the compilation."""
    with _lock:
        listeners = list(_compile_listeners)
    for listener in listeners:
        try:
            listener(label, seconds, kept)
        except Exception:
            pass


_compile_thread = threading.local()
_listening = False


def _on_monitoring_event(event: str, **kwargs) -> None:
    if event == "/jax/compilation_cache/cache_hits":
        _compile_thread.hits = getattr(_compile_thread, "hits", 0) + 1


def _persistent_cache_hits() -> int:
    """Hits of JAX's persistent compilation cache in this thread so far.

    An executable that JAX loaded from its persistent cache does not serialize
    completely on a CPU (XLA leaves out kernels, and the stored copy fails in a
    new process with "Function ... not found"); such a compile is kept in memory
    only, never written to the store.
    """
    global _listening
    with _lock:
        if not _listening:
            jax.monitoring.register_event_listener(_on_monitoring_event)
            _listening = True
    return getattr(_compile_thread, "hits", 0)
