"""The layout's rules, checked on the source: behaviour on the class that owns it,
modules and functions of a size a reader takes in."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("deployjax", "optimize")
#: The one module that may ask which extraction system it has.
SYSTEMS_MODULE = Path("deployjax/_model/systems.py")
SYSTEM_KINDS = {"mortar", "drogue", "rocket"}
SYSTEM_CLASSES = {"Mortar", "Drogue", "Rocket", "AbstractExtractionSystem"}
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 100


def _sources():
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            yield path.relative_to(ROOT), ast.parse(path.read_text())


def _names(node) -> set[str]:
    return {n.id for n in ast.walk(node) if isinstance(n, ast.Name)} | {
        n.attr for n in ast.walk(node) if isinstance(n, ast.Attribute)
    }


def system_dispatch(tree: ast.AST) -> list[tuple[int, str]]:
    """Where ``tree`` asks which extraction system it has: ``isinstance`` with a
    system class, ``getattr`` on a system, a comparison with a system's name."""
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            if node.func.id == "isinstance" and len(node.args) == 2:
                if _names(node.args[1]) & SYSTEM_CLASSES:
                    found.append((node.lineno, "isinstance"))
            if node.func.id in ("getattr", "hasattr") and node.args:
                if "system" in _names(node.args[0]):
                    found.append((node.lineno, node.func.id))
        if isinstance(node, ast.Compare):
            constants = {
                c.value
                for c in ast.walk(node)
                if isinstance(c, ast.Constant) and isinstance(c.value, str)
            }
            if constants & SYSTEM_KINDS:
                found.append((node.lineno, "comparison with a system name"))
    return found


def test_the_dispatch_counter_sees_each_form():
    planted = ast.parse(
        "isinstance(s, Rocket)\n"
        "isinstance(s, (Mortar, Drogue))\n"
        "getattr(system, 'drag_area', 0.0)\n"
        "getattr(case.system, 'burnout_time', None)\n"
        "name == 'mortar'\n"
        "kind in ('drogue', 'rocket')\n"
        "isinstance(x, float)\n"
        "getattr(case, 'name')\n"
        "name == 'all'\n"
    )
    assert [line for line, _ in system_dispatch(planted)] == [1, 2, 3, 4, 5, 6]


def test_nothing_outside_the_systems_module_asks_which_system_it_has():
    offences = [
        f"{path}:{line}: {what}"
        for path, tree in _sources()
        if path != SYSTEMS_MODULE
        for line, what in system_dispatch(tree)
    ]
    assert offences == [], "\n".join(offences)


@pytest.mark.parametrize("package", PACKAGES)
def test_modules_and_functions_are_of_a_readable_size(package):
    long = []
    for path, tree in _sources():
        if path.parts[0] != package:
            continue
        lines = len((ROOT / path).read_text().splitlines())
        if lines > MAX_MODULE_LINES:
            long.append(f"{path}: {lines} lines")
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    long.append(f"{path}:{node.lineno} {node.name}: {length} lines")
    assert long == [], "\n".join(long)


def test_the_internals_page_names_every_module():
    # docs/internals.md is the map of deployjax's and optimize's trees: a module it does not name
    # is a room nobody can find.
    page = (ROOT / "docs" / "internals.md").read_text()
    missing = []
    for package in ("deployjax", "optimize"):
        missing += [
            str(path.relative_to(ROOT))
            for path in sorted((ROOT / package).rglob("*.py"))
            if path.name not in ("__init__.py", "__main__.py") and path.name not in page
        ]
        missing += [
            f"{package}/{path.name}/"
            for path in sorted((ROOT / package).iterdir())
            if path.is_dir()
            and path.name.startswith("_")
            and path.name != "__pycache__"
            and f"{path.name}/" not in page
        ]
    assert missing == [], missing
