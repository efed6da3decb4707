import copy
import os
import shutil
import tempfile
import tomllib
from pathlib import Path

import jax
import pytest

jax.config.update("jax_enable_x64", True)

# One compilation cache and program store for the whole run: every xdist worker and
# every command-line subprocess inherits it, so a program one test compiles is loaded
# by the others (as on a user's machine after the first command). The process that
# creates it (the xdist controller, or the only process) removes it at the end.
_OWN_CACHE = "DEPLOYJAX_CACHE_DIR" not in os.environ
if _OWN_CACHE:
    os.environ["DEPLOYJAX_CACHE_DIR"] = tempfile.mkdtemp(prefix="deployjax-tests-")


def pytest_unconfigure(config):
    if _OWN_CACHE:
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
