"""What several test modules share: running the command line (or Python) as a process
of its own, central differences, editing a case-file dict by parameter path, and
turning the session's runtime checks of annotations off around a call.

Test modules import it as ``from helpers import ...`` (pytest puts ``tests/`` on
``sys.path``, as for ``reference.py``). It imports neither deployjax nor optimize
(conftest.py installs the type-check hook before they are first imported) nor JAX
at import time: ``reference.py``, plain NumPy and SciPy, uses it too."""

import contextlib
import json
import os
import re
import subprocess
import sys
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

#: The repository's root.
ROOT = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------------------
# Processes of their own.
# --------------------------------------------------------------------------------------


def run_python(
    *args: object,
    env: Mapping[str, str] | None = None,
    cwd: str | os.PathLike | None = None,
    timeout: float = 600,
    input_text: str | None = None,
) -> subprocess.CompletedProcess[str]:
    """``python ARGS...`` with this interpreter, as a process of its own: its exit
    status, stdout and stderr (text). ``env``: variables set (or replaced) in this
    process's environment for it; ``input_text``: its standard input."""
    return subprocess.run(
        [sys.executable, *map(str, args)],
        capture_output=True,
        input=input_text,
        text=True,
        timeout=timeout,
        cwd=cwd,
        env=None if env is None else {**os.environ, **env},
    )


def run_deployjax(*args: object, **options: Any) -> subprocess.CompletedProcess[str]:
    """``deployjax ARGS...`` (``python -m deployjax``) as a process of its own, where
    the process matters: the exit status a shell sees, what reaches stdout and
    stderr, what is imported. (The fixture ``run_cli`` runs the command line's
    ``main`` in the test's process, without a process's seconds of imports.)
    ``options``: those of `run_python`."""
    return run_python("-m", "deployjax", *args, **options)


def deployjax_json(*args: object, **options: Any) -> Any:
    """The JSON document that ``deployjax ARGS...`` (a process of its own, as
    `run_deployjax`) prints; fails the test unless it exits with status 0."""
    done = run_deployjax(*args, **options)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout)


# --------------------------------------------------------------------------------------
# Central differences.
# --------------------------------------------------------------------------------------


def central_difference(
    f: Callable[[float], Any],
    x: float,
    step: float | None = None,
    *,
    rel_step: float = 1e-6,
) -> Any:
    """d f / d x at ``x`` by a central difference, ``(f(x + h) - f(x - h)) / 2h``:
    a float, or for an ``f`` that returns a pytree of scalars (a dict of outputs, a
    tuple) the same pytree of floats. ``h`` is ``step``, else ``rel_step`` times
    ``max(|x|, 1)``."""
    import jax

    h = rel_step * max(abs(x), 1.0) if step is None else step
    up, down = f(x + h), f(x - h)
    return jax.tree.map(lambda u, d: (float(u) - float(d)) / (2 * h), up, down)


def parameter_difference(
    f: Callable[[Any], Any],
    case: Any,
    path: str,
    step: float | None = None,
    *,
    rel_step: float = 1e-6,
) -> Any:
    """d f(case) / d (the parameter of ``case`` at ``path``) by a central difference
    (`central_difference`; ``deployjax.set_parameter`` moves the parameter). At an
    end of the parameter's physical range (``set_parameter`` refuses a step across
    it) the difference is one-sided, of the same second order:
    ``(-3 f(x) + 4 f(x + h) - f(x + 2h)) / 2h``, or its mirror image."""
    import jax

    from deployjax import CaseError, get_parameter, set_parameter

    x = float(get_parameter(case, path))
    h = rel_step * max(abs(x), 1.0) if step is None else step
    try:
        set_parameter(case, path, x - h)
        set_parameter(case, path, x + h)
    except CaseError:
        sign = -1.0
        try:
            set_parameter(case, path, x - 2 * h)
        except CaseError:
            sign = 1.0  # the range ends below x: step up
        values = [f(set_parameter(case, path, x + sign * k * h)) for k in (0, 1, 2)]
        return jax.tree.map(
            lambda a, b, c: sign * (-3 * float(a) + 4 * float(b) - float(c)) / (2 * h),
            *values,
        )
    return central_difference(lambda value: f(set_parameter(case, path, value)), x, h)


# --------------------------------------------------------------------------------------
# A case-file dict edited by parameter path.
# --------------------------------------------------------------------------------------


def split_path(path: str) -> list[str | int]:
    """``"a.b[1].c"`` or ``"a.b.1.c"`` -> ``["a", "b", 1, "c"]``."""
    return [int(t) if t.isdigit() else t for t in re.findall(r"\w+", path)]


def _parent(data: Any, path: str) -> tuple[Any, str | int]:
    *head, last = split_path(path)
    for token in head:
        data = data[token]
    return data, last


def set_path(data: Any, path: str, value: Any) -> None:
    """Set the value at a parameter path (``"parachute.sections[0].friction"``) of
    a case-file dict, in place."""
    parent, last = _parent(data, path)
    parent[last] = value


def delete_path(data: Any, path: str) -> None:
    """Remove the entry at a parameter path of a case-file dict, in place."""
    parent, last = _parent(data, path)
    del parent[last]


# --------------------------------------------------------------------------------------
# The session's runtime checks of annotations (conftest.py).
# --------------------------------------------------------------------------------------


@contextlib.contextmanager
def without_type_checks() -> Iterator[None]:
    """The runtime checks of annotations (conftest.py's hook) turned off inside: for
    a test of deployjax's own refusal of an argument its annotations rule out."""
    import jaxtyping

    previous = jaxtyping.config.jaxtyping_disable
    jaxtyping.config.update("jaxtyping_disable", True)
    try:
        yield
    finally:
        jaxtyping.config.update("jaxtyping_disable", previous)


#: The command line's notices on stderr while a program compiles (a cold cache).
_COMPILE_NOTICE = re.compile(r"^deployjax: (compiling .*|.* compiled in [0-9.]+ s)$")


def compile_notices(stderr: str) -> list[str]:
    """The compile notices of a run's stderr, each without its time."""
    return [
        re.sub(r" [0-9.]+ s$", "", line)
        for line in stderr.splitlines()
        if _COMPILE_NOTICE.match(line)
    ]


def without_compile_notices(stderr: str) -> str:
    """A run's stderr without its compile notices (what it says whatever the
    cache holds)."""
    return "".join(
        line
        for line in stderr.splitlines(keepends=True)
        if not _COMPILE_NOTICE.match(line.rstrip("\n"))
    )


def without_inflation(case_dict: dict) -> dict:
    """A case's dict without its ``[inflation]`` table and the constraint on it: the
    deployment alone, for the tests of the deployment (the opening is
    tests/test_inflation.py's). Its programs compile in about 60 % of the time of
    the default case's (measured: the simulation 8.2 s against 13.9 s)."""
    case_dict = {k: v for k, v in case_dict.items() if k != "inflation"}
    constraints = dict(case_dict.get("constraints", {}))
    constraints.pop("max_opening_load", None)
    return {**case_dict, "constraints": constraints}


def without_feedback(stderr: str) -> str:
    """A run's stderr without what it says while it works ("deployjax: ..." lines:
    compile notices, and progress when stderr is not a terminal)."""
    return "".join(
        line
        for line in stderr.splitlines(keepends=True)
        if not line.startswith("deployjax: ")
    )


#: Sample 89303 of ``deployjax montecarlo`` (built-in dispersed case, seed 0), found
#: beside the Numba peer (benchmarks/peer_numba.py): x reaches the total length
#: (42 m) at only 0.08 m/s, and the rate would fall through zero soon after; the
#: scipy reference, which finds events by sign at its step ends, sees a stall there.
PASSES_THEN_STALLS = {
    "mortar.ejection_velocity": 39.91170472018424,
    "parachute.sections[0].friction": 34.88611450028159,
    "parachute.sections[0].pressure_parameter": 0.06585065892014645,
    "atmosphere.density": 0.0045026855113084645,
    "flight.velocity": 469.81157308355546,
}
