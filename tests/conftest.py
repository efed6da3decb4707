import copy
import os
import shutil
import tempfile
import tomllib
from pathlib import Path

import jax
import pytest

jax.config.update("jax_enable_x64", True)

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
    tests). The slowest groups run first."""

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
    items.sort(key=rank)


def pytest_configure(config):
    # The suite keeps its compiled programs on disk, as the command line does
    # (deployjax.enable_cache; a library call never turns the cache on by itself).
    import deployjax

    deployjax.enable_cache()
