"""ruff lint and format checks over the repository (part of the test suite)."""

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TARGETS = ["deployjax", "optimize", "tests", "benchmarks"]


@pytest.mark.parametrize("command", [["check"], ["format", "--check"]])
def test_ruff(command):
    ruff = shutil.which("ruff")
    assert ruff is not None, "ruff is in the [test] extra; install it with .[test]"
    done = subprocess.run(
        [ruff, *command, *TARGETS], cwd=ROOT, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stdout + done.stderr
