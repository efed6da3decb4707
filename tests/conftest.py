import copy
import functools
import os
import re
import shutil
import sys
import tempfile
import tomllib
from pathlib import Path

import jax
import pytest

jax.config.update("jax_enable_x64", True)

# Runtime checks of the annotations for the test session: every function and Module
# of deployjax and optimize is decorated as it is imported with
# ``jaxtyping.jaxtyped(typechecker=...)`` and beartype, which check the arguments and
# results of each call against their annotations (array shapes and dtypes with
# jaxtyping's, the rest with beartype; an int is a float, as for mypy). Under a jit
# they are checked when the function is traced. A program that the store loads from
# the suite's kept cache is not traced again: for checks inside every program, run
# with an empty cache (DEPLOYJAX_CACHE_DIR). Subprocesses (the command line run as a
# process, the notebooks' kernels) are not checked.
#
# DEPLOYJAX_TYPECHECK: unset or 1, a violation fails the test (a TypeCheckError),
# except those of the functions in KNOWN_VIOLATIONS, which are listed after the run;
# warn, no violation fails a test, each is listed after the run; 0, no checks. A test
# of deployjax's own refusal of what its annotations rule out turns the checks off
# around the call (`helpers.without_type_checks`).
TYPECHECK = os.environ.get("DEPLOYJAX_TYPECHECK", "1").strip().lower()

#: Annotations that calls in the suite contradict, each to be fixed in deployjax's
#: or optimize's source (issue 30, item 8): their violations are listed after the
#: run, not failures. An entry is a function, or ``Class.*``: all of a class's.
KNOWN_VIOLATIONS: set[str] = set()

#: Violations that fail no test, listed after the run: (function, parameter or
#: "return") -> (the first test, the message).
VIOLATIONS: dict[tuple[str, str], tuple[str, str]] = {}
_VIOLATION = re.compile(r"^\w[\w ]* (\S+)\(\) (?:parameter (\w+)|(return))")


class _ListedViolation(TypeError):
    """A violation to list, not to fail on (beartype raises it)."""


def _listed(name: str) -> bool:
    return TYPECHECK == "warn" or any(
        name == known or (known.endswith(".*") and name.startswith(known[:-1]))
        for known in KNOWN_VIOLATIONS
    )


def typechecker(function):
    """beartype, for ``jaxtyping.jaxtyped``, with the numeric tower (an int is a
    float); a violation in a function that `_listed` names is recorded in
    `VIOLATIONS` instead of raised."""
    from beartype import BeartypeConf, beartype

    if not _listed(f"{function.__module__}.{function.__qualname__}"):
        return beartype(function, conf=BeartypeConf(is_pep484_tower=True))
    conf = BeartypeConf(is_pep484_tower=True, violation_type=_ListedViolation)
    checked = beartype(function, conf=conf)

    def check(*args, **kwargs):
        try:
            return checked(*args, **kwargs)
        except _ListedViolation as violation:
            message = " ".join(str(violation).split())
            found = _VIOLATION.match(message)
            key = (found[1], found[2] or found[3]) if found else (message[:80], "")
            test = os.environ.get("PYTEST_CURRENT_TEST", "").rsplit(" ", 1)[0]
            VIOLATIONS.setdefault(key, (test, message))

    return functools.wraps(function)(check)


if TYPECHECK not in ("", "0", "off", "no", "false"):
    import jaxtyping

    try:
        import beartype  # noqa: F401
    except ImportError as missing:
        raise ImportError(
            "beartype is in the [test] extra (install it with .[test]); "
            "DEPLOYJAX_TYPECHECK=0 runs the suite without the runtime type checks"
        ) from missing

    _early = sorted(
        name for name in sys.modules if name.split(".")[0] in ("deployjax", "optimize")
    )
    assert not _early, f"imported before the type-check hook: {_early}"
    jaxtyping.install_import_hook(["deployjax", "optimize"], "conftest.typechecker")

# One compilation cache and program store for the suite: every xdist worker and every
# command-line subprocess inherits it, so a program one test compiles is loaded by the
# others (as on a user's machine after the first command). It is kept between runs on
# a machine ($XDG_CACHE_HOME/deployjax/tests, else ~/.cache/deployjax/tests), as a
# user's own cache is: a later run loads what an earlier one compiled. That cannot
# serve a stale program: JAX's executables are keyed by the program itself, the
# store's by the source of deployjax and optimize (`deployjax._runtime.store`). For a run
# with an empty cache, set DEPLOYJAX_CACHE_DIR to an empty directory; tests of the
# caches themselves use folders of their own.
_OWN_CACHE = "DEPLOYJAX_CACHE_DIR" not in os.environ

#: The suite's kept cache is pruned to three quarters of this (bytes) when a run
#: starts above it: least recently read or written files first (about 170 MB per
#: state of the source).
SUITE_CACHE_BYTES = 2**30


def _suite_cache() -> Path | None:
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    directory = Path(base) / "deployjax" / "tests"
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return directory if os.access(directory, os.W_OK) else None


def _prune(directory: Path, limit: int) -> None:
    """Remove the least recently used executables and stored programs of
    ``directory`` (not lock files, not mypy's folder) until it holds under 3/4 of
    ``limit``, if it holds more than ``limit``."""
    entries = []
    for folder in (directory, directory / "exported"):
        for path in folder.glob("*"):
            if path.name.startswith(".") or not path.is_file():
                continue
            try:
                stat = path.stat()
            except OSError:
                continue
            entries.append((max(stat.st_atime, stat.st_mtime), stat.st_size, path))
    total = sum(size for _, size, _ in entries)
    if total <= limit:
        return
    for _, size, path in sorted(entries):
        if total <= limit * 3 // 4:
            break
        path.unlink(missing_ok=True)
        total -= size


_TEMPORARY_CACHE = False
if _OWN_CACHE:
    _kept = _suite_cache()
    if _kept is not None:
        _prune(_kept, SUITE_CACHE_BYTES)
        os.environ["DEPLOYJAX_CACHE_DIR"] = str(_kept)
    else:  # no writable home: a cache for this run only
        _TEMPORARY_CACHE = True
        os.environ["DEPLOYJAX_CACHE_DIR"] = tempfile.mkdtemp(prefix="deployjax-tests-")


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    """(pytest-xdist, on the controller) A worker's listed violations."""
    for function, what, test, message in node.workeroutput.get("violations", []):
        VIOLATIONS.setdefault((function, what), (test, message))


def pytest_sessionfinish(session):
    workeroutput = getattr(session.config, "workeroutput", None)
    if workeroutput is not None:  # an xdist worker: to the controller
        workeroutput["violations"] = [[*k, *v] for k, v in VIOLATIONS.items()]


def pytest_terminal_summary(terminalreporter):
    if not VIOLATIONS:
        return
    terminalreporter.section(f"annotation violations ({len(VIOLATIONS)})")
    for (function, what), (test, message) in sorted(VIOLATIONS.items()):
        terminalreporter.write_line(f"{function} {what} [{test}]")
        terminalreporter.write_line(f"    {message[:1500]}")


def pytest_unconfigure(config):
    if _TEMPORARY_CACHE:
        shutil.rmtree(os.environ["DEPLOYJAX_CACHE_DIR"], ignore_errors=True)


DEFAULT_CASE = (
    Path(__file__).resolve().parents[1] / "deployjax" / "cases" / "default.toml"
)


@pytest.fixture
def default_dict():
    """The built-in default case as a plain dict (a fresh copy per test)."""
    return copy.deepcopy(_default_dict())


@pytest.fixture
def run_cli(capsys):
    """``deployjax ARGS...`` run by the command line's ``main`` in this process:
    returns (exit status, stdout, stderr). For what happens before and after the
    JAX work (a process of its own would add seconds of imports per call); the
    installed console script is run as a subprocess where the process matters."""
    from deployjax.internal import main

    def run(*args):
        try:
            status = main([str(arg) for arg in args])
        except SystemExit as done:  # argparse's own refusals and --help
            status = done.code
        captured = capsys.readouterr()
        return status, captured.out, captured.err

    return run


def _default_dict():
    if not hasattr(_default_dict, "cache"):
        _default_dict.cache = tomllib.loads(DEFAULT_CASE.read_text())
    return _default_dict.cache


#: Test modules that take minutes: scheduled first, with the notebooks, so that the
#: workers finish together.
SLOW_MODULES = (
    "test_optimizer",
    "test_robust",
    "test_montecarlo",
    "test_groundtest",
    "test_gradients",
    "test_minimum",
    "test_cli",
    "test_types",
)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Groups for ``pytest-xdist --dist loadgroup`` (the suite runs on every core):
    a test module's tests stay on one worker (its module-scoped fixtures are
    computed once), and each notebook is a group of its own (they are the slowest
    tests). The slowest groups run first, unless ``DEPLOYJAX_TEST_ORDER=given``
    (benchmarks/mutation.py: the fastest tests that can kill a mutant run first,
    in the order its groups name them)."""

    def rank(item):
        module = item.module.__name__ if item.module else ""
        if module.endswith("test_notebooks"):
            return 0
        return 1 if module.rsplit(".", 1)[-1] in SLOW_MODULES else 2

    for item in items:
        if item.get_closest_marker("xdist_group"):
            continue
        name = item.module.__name__ if item.module else item.nodeid
        if name.endswith("test_notebooks") and "[" in item.name:
            name = item.name
        item.add_marker(pytest.mark.xdist_group(name))
    if os.environ.get("DEPLOYJAX_TEST_ORDER", "") != "given":
        items.sort(key=rank)


def pytest_configure(config):
    # The suite keeps its compiled programs on disk, as the command line does
    # (deployjax.enable_cache; a library call never turns the cache on by itself).
    import deployjax

    deployjax.enable_cache()
