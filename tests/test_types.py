"""mypy over deployjax and optimize (part of the test suite).

The configuration is pyproject.toml's ``[tool.mypy]`` (the packages checked, the
strictness, the overrides). mypy's cache is kept in the suite's cache directory
(``$DEPLOYJAX_CACHE_DIR/mypy``, see conftest.py), so that a clean clone of the
repository finds it warm: an empty one takes a minute or two on 2 cores (most of it
reading JAX's and NumPy's annotations), a warm one a second or two."""

import importlib.util
import os
from pathlib import Path

from helpers import ROOT, run_python


def test_mypy():
    assert importlib.util.find_spec("mypy") is not None, (
        "mypy is in the [test] extra; install it with .[test]"
    )
    cache = Path(os.environ["DEPLOYJAX_CACHE_DIR"]) / "mypy"
    done = run_python("-m", "mypy", "--cache-dir", cache, cwd=ROOT, timeout=None)
    assert done.returncode == 0, done.stdout + done.stderr
