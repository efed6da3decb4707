"""ruff lint and format checks over the repository (part of the test suite)."""

import ast
import re
import shutil
import subprocess
import textwrap
from pathlib import Path

import pytest
from helpers import ROOT

TARGETS = ["deployjax", "optimize", "tests", "benchmarks"]


@pytest.mark.parametrize("command", [["check"], ["format", "--check"]])
def test_ruff(command):
    ruff = shutil.which("ruff")
    assert ruff is not None, "ruff is in the [test] extra; install it with .[test]"
    done = subprocess.run(
        [ruff, *command, *TARGETS], cwd=ROOT, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stdout + done.stderr


#: A private module of deployjax or optimize (``deployjax._x``, ``optimize._x.y``) or
#: a private name imported from one of their modules (``deployjax._x`` for ``from
#: deployjax import _x``, ``deployjax.internal._y``).
PRIVATE = re.compile(r"^(deployjax|optimize)(\.\w+)*\._")


def _is_private_name(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _tree_imports(tree: ast.AST) -> list[str]:
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.extend(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append(node.module)
            if not PRIVATE.match(node.module):  # (else the module is the offence)
                found.extend(
                    f"{node.module}.{alias.name}"
                    for alias in node.names
                    if _is_private_name(alias.name)
                )
        elif (
            isinstance(node, ast.Constant)
            and isinstance(node.value, str)
            and "import" in node.value
        ):
            # A program in a string (run by ``python -c`` as a process of its own).
            try:
                program = ast.parse(textwrap.dedent(node.value))
            except SyntaxError:
                continue
            found.extend(_tree_imports(program))
    return found


def _imports(path: Path) -> list[str]:
    """The absolute modules that a file imports, also in the programs it holds as
    strings; a private name imported from a module counts as ``module._name``."""
    return _tree_imports(ast.parse(path.read_text()))


def test_packages_meet_at_public_seams():
    # optimize, the tests and the benchmarks use deployjax's public API or its
    # documented internal namespace (deployjax.internal), never a private module
    # or name; the tests use optimize's likewise; deployjax never imports optimize.
    offences = []
    for folder in ("optimize", "tests", "benchmarks"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            offences += [
                f"{path.relative_to(ROOT)}: {module}"
                for module in _imports(path)
                if PRIVATE.match(module)
            ]
    for path in sorted((ROOT / "deployjax").rglob("*.py")):
        offences += [
            f"{path.relative_to(ROOT)}: {module}"
            for module in _imports(path)
            if module == "optimize" or module.startswith("optimize.")
        ]
    assert not offences, "\n".join(offences)


# Each form of import, with the package's name as ``{}`` (so that this file's own
# strings are no programs that import a private name).
PRIVATE_FORMS = [
    "import {}._x",
    "import {}._x as x",
    "import {}._x.y",
    "import json, {}._x",
    "from {}._x import y",
    "from {}._x.y import z",
    "from {} import _x",
    "from {} import _x as x",
    "from {} import simulate, _x",
    "from {}.internal import _x",
    "def f():\n    from {} import _x",
    'PROGRAM = """\nimport sys\nfrom {} import _x\n"""',
    "PROGRAM = 'import sys; from {}._x import main; main()'",
]
PUBLIC_FORMS = [
    "import {}",
    "import {} as dj",
    "import {}.internal",
    "from {} import simulate",
    "from {} import __version__",
    "from {}.internal import main",
    "from . import _x",
    "from ._x import y",
    "import {}_other._x",
    "DOC = 'the {}._x module is private'",
]


@pytest.mark.parametrize("package", ["deployjax", "optimize"])
@pytest.mark.parametrize("form", PRIVATE_FORMS)
def test_the_seam_check_sees_each_private_import(tmp_path, form, package):
    path = tmp_path / "example.py"
    path.write_text(form.format(package) + "\n")
    assert any(PRIVATE.match(module) for module in _imports(path)), form


@pytest.mark.parametrize("package", ["deployjax", "optimize"])
@pytest.mark.parametrize("form", PUBLIC_FORMS)
def test_the_seam_check_passes_public_imports(tmp_path, form, package):
    path = tmp_path / "example.py"
    path.write_text(form.format(package) + "\n")
    assert not any(PRIVATE.match(module) for module in _imports(path)), form
