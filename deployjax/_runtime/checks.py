"""equinox's runtime checks traced as NaN instead of a host callback.

equinox's checks (``eqx.error_if``) lower to a host callback that raises, and
lineax checks every *tangent* linear solve that way whatever its caller asks
(optimistix's implicit derivative of an event time is one). An executable with a
host callback refers to Python objects of its process: neither the program store
(`deployjax._runtime.store`) nor JAX's persistent compilation cache can keep it, so a program that
differentiates the simulation, deployjax's own or one a user writes with
``jax.jit(jax.jacfwd(...))``, would be traced and compiled again by every process.
In the ``"nan"`` mode (equinox's ``EQX_ON_ERROR=nan``) a failed check gives NaN
instead: a derivative that does not exist (a singular event Jacobian) is then NaN,
as deployjax reports every failure, as a value. The primal simulation has no such
check (diffrax runs with ``throw=False`` and reports failures as a status).

The mode is read when a check is traced, so it is set while deployjax's own code
traces (`checks_as_nan`) and restored after. It is set by equinox's module global
``equinox._errors.EQX_ON_ERROR`` because equinox offers no public scoped setting:
its public configuration is the environment variable ``EQX_ON_ERROR``, read once
when equinox is imported, which would change the checks of the user's own code
too. The write is scoped (restored when the outermost block ends) and a test
(tests/test_imports.py) fails if equinox stops reading that global. What a transformation traces after
deployjax's function has returned (the transpose of reverse mode) is traced in the
caller's mode; with the stack pinned in pyproject.toml a ``jax.grad`` of
`deployjax.simulate_case` has no host callback either.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from typing import Any

_lock = threading.Lock()
_depth = 0
_saved: Any = None  # the caller's mode (equinox's type: a Literal of modes)


@contextlib.contextmanager
def checks_as_nan() -> Iterator[None]:
    """Trace equinox's checks in their ``"nan"`` mode inside the block (nested blocks,
    and blocks in several threads, restore the caller's mode when the last ends)."""
    global _depth, _saved
    import equinox._errors as errors  # the module global the checks read

    with _lock:
        if _depth == 0:
            _saved, errors.EQX_ON_ERROR = errors.EQX_ON_ERROR, "nan"
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0:
                errors.EQX_ON_ERROR = _saved
