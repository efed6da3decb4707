"""ruff lint and format checks over the repository (part of the test suite)."""

import ast
import re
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


def _imports(path: Path) -> list[str]:
    """The absolute modules that a file imports."""
    tree = ast.parse(path.read_text())
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.extend(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append(node.module)
    return found


def test_packages_meet_at_public_seams():
    # optimize, the tests and the benchmarks use deployjax's public API or its
    # documented internal namespace (deployjax.internal), never a private module;
    # the tests use optimize's likewise; deployjax never imports optimize.
    private = re.compile(r"^(deployjax|optimize)\._")
    offences = []
    for folder in ("optimize", "tests", "benchmarks"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            offences += [
                f"{path.relative_to(ROOT)}: {module}"
                for module in _imports(path)
                if private.match(module)
            ]
    for path in sorted((ROOT / "deployjax").rglob("*.py")):
        offences += [
            f"{path.relative_to(ROOT)}: {module}"
            for module in _imports(path)
            if module == "optimize" or module.startswith("optimize.")
        ]
    assert not offences, "\n".join(offences)
