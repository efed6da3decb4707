"""The distribution a user installs: the wheel built from this tree carries every
module, the built-in cases, the type information (py.typed and the public stubs) and
the licence, and declares what pyproject.toml says."""

import shutil
import subprocess
import sys
import tomllib
import zipfile
from email.parser import Parser
from pathlib import Path

import pytest
from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("deployjax", "optimize")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> zipfile.ZipFile:
    # Built from a copy of what a source distribution holds, so that the build
    # writes nothing into the working tree (build/, *.egg-info).
    source = tmp_path_factory.mktemp("source")
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, source / name)
    for package in PACKAGES:
        shutil.copytree(
            ROOT / package,
            source / package,
            ignore=shutil.ignore_patterns("__pycache__"),
        )
    out = tmp_path_factory.mktemp("wheel")
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "-q",
            "-w",
            str(out),
            str(source),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    (path,) = out.glob("deployjax-*.whl")
    return zipfile.ZipFile(path)


def _dist_info(wheel: zipfile.ZipFile, name: str) -> str:
    (member,) = [m for m in wheel.namelist() if m.endswith(f".dist-info/{name}")]
    return wheel.read(member).decode()


def test_the_wheel_carries_every_module_case_stub_and_marker(wheel):
    names = set(wheel.namelist())
    expected = set()
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*"):
            if path.suffix in (".py", ".pyi") or path.name == "py.typed":
                expected.add(path.relative_to(ROOT).as_posix())
    expected |= {
        p.relative_to(ROOT).as_posix()
        for p in (ROOT / "deployjax" / "cases").glob("*.toml")
    }
    assert {"deployjax/py.typed", "optimize/py.typed"} <= expected
    assert {"deployjax/__init__.pyi", "optimize/__init__.pyi"} <= expected
    assert expected - names == set()
    # Nothing of the repository beside the two packages.
    tops = {
        n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")
    }
    assert tops == set(PACKAGES)


def test_the_wheel_carries_the_licence_and_the_declared_metadata(wheel):
    (licence,) = [
        m for m in wheel.namelist() if m.endswith(".dist-info/licenses/LICENSE")
    ]
    assert wheel.read(licence).decode() == (ROOT / "LICENSE").read_text()
    assert "MIT License" in (ROOT / "LICENSE").read_text()
    metadata = Parser().parsestr(_dist_info(wheel, "METADATA"))
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert metadata["License-Expression"] == project["license"] == "MIT"
    assert metadata["Version"] == project["version"]
    assert "Typing :: Typed" in metadata.get_all("Classifier")
    # The run-time requirements (those without an extra's marker), as declared.
    required = {
        str(r)
        for r in map(Requirement, metadata.get_all("Requires-Dist"))
        if r.marker is None
    }
    assert required == {str(Requirement(r)) for r in project["dependencies"]}
    entry_points = _dist_info(wheel, "entry_points.txt")
    assert "deployjax = deployjax._cli.main:main" in entry_points
    assert "optimize = optimize._cli:register" in entry_points


def test_the_version_is_the_installed_metadata():
    import deployjax

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert deployjax.__version__ == project["version"]
