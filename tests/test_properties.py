"""Property-based tests of the command line's doors (Hypothesis): case files with
valid, edge and invalid values for every key of the schema, option sets and output
paths. Whatever comes in, a command ends with exit status 0, 1 or 2 and no
traceback; with --json, stdout is strict JSON (or empty on a refusal); no input
file changes; a refusal (2) is one line naming the problem and writes nothing.

Two profiles (``HYPOTHESIS_PROFILE``): ``suite`` (the default: a fixed budget of
examples, derandomized, so that the suite's time stays bounded) and ``nightly``
(2,000 examples per test, random; see docs/verification.md)."""

import copy
import json
import math
import os
import tomllib

import pytest
import tomli_w
from helpers import ROOT, set_path, split_path

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from deployjax.internal import SECTION_KEYS, TABLES  # noqa: E402

settings.register_profile(
    "suite",
    max_examples=20,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
settings.register_profile(
    "nightly",
    max_examples=2000,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "suite"))

BASE = tomllib.loads((ROOT / "deployjax" / "cases" / "dispersed.toml").read_text())

#: Keys whose value is part of the compiled program's structure (a new value
#: compiles a new program): given only values the case file refuses, so that the
#: budget goes to values, not to compilations.
STATIC = {"simulation.max_steps", "deployment.system", "atmosphere.model"}


def _key_paths() -> list[str]:
    """Every key of the schema that the base case's tables hold, by path."""
    paths = []
    for table, rule in TABLES.items():
        if table in BASE:
            paths += [f"{table}.{key}" for key in rule.keys]
    for i in range(len(BASE["parachute"]["sections"])):
        paths += [f"parachute.sections[{i}].{key}" for key in SECTION_KEYS]
    for i, entry in enumerate(BASE["dispersions"]):
        paths += [f"dispersions[{i}].{key}" for key in entry]
    paths += ["optimize.structure_weight_per_reaction_load", "atmosphere.density"]
    return sorted(set(paths))


KEYS = _key_paths()

#: Numbers at the edges of the number line and of physical meaning.
EDGE_NUMBERS = [0.0, -0.0, -1.0, 1e-308, 5e-324, 1e308, -1e308, 1e-9, 1e9, 2**63]
#: Values of the wrong type.
WRONG_TYPES = ["fast", True, [1.0, 2.0], {"x": 1.0}, ""]


def _value_for(original):
    """Values for a key whose base value is ``original``: near it, edges, wrong
    types, non-finite numbers (TOML writes them as nan and inf)."""
    options = [st.sampled_from(EDGE_NUMBERS), st.sampled_from(WRONG_TYPES)]
    options.append(st.sampled_from([math.nan, math.inf, -math.inf]))
    if isinstance(original, int | float) and not isinstance(original, bool):
        options.append(
            st.floats(0.01, 100.0).map(lambda factor: float(original) * factor)
        )
        options.append(st.floats(-1e12, 1e12, allow_nan=False))
    return st.one_of(options)


def _get(data, path):
    node = data
    for token in split_path(path):
        node = node[token]
    return node


@st.composite
def case_files(draw):
    """The dispersed case with one to three keys changed, removed or added."""
    data = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(KEYS))
        try:
            original = _get(data, path)
        except (KeyError, IndexError, TypeError):
            original = None
        action = draw(st.sampled_from(["value", "value", "value", "remove", "unknown"]))
        table, _, key = path.rpartition(".")
        try:
            parent = _get(data, table)
        except (KeyError, IndexError, TypeError):
            continue
        if not isinstance(parent, dict):
            continue
        if action == "remove":
            parent.pop(key, None)
        elif action == "unknown":
            parent[key + "_typo"] = 1.0
        else:
            value = draw(_value_for(original))
            if path in STATIC and isinstance(value, int | float):
                value = -1  # refused: the budget is not spent compiling
            set_path(data, path, value)
    return data


def _write(path, data) -> bytes:
    text = tomli_w.dumps(data)
    path.write_text(text)
    return path.read_bytes()


def _check_ending(status, out, err, *, json_output: bool, command: str):
    assert status in (0, 1, 2), (status, err[-2000:])
    assert "Traceback" not in err, err[-4000:]
    if status == 2:
        # One line naming the problem (after argparse's usage, for its own refusals).
        # (Warnings and the "deployjax: ..." notices of work done apart.)
        lines = [
            line
            for line in err.strip().splitlines()
            if "warning:" not in line and not line.startswith("deployjax: ")
        ]
        errors = [line for line in lines if f"deployjax {command}: error:" in line]
        assert len(errors) == 1 and lines[-1] == errors[0], err
        assert all(line.startswith(("usage:", " ")) for line in lines[:-1]), err
        assert out == ""
    elif json_output:
        document = json.loads(out)  # strict: no NaN or Infinity
        assert "NaN" not in out and "Infinity" not in out
        assert isinstance(document, dict)


@given(data=case_files())
def test_any_case_file_ends_cleanly(run_cli, tmp_path, data):
    case = tmp_path / "case.toml"
    before = _write(case, data)
    status, out, err = run_cli("simulate", case, "--json")
    _check_ending(status, out, err, json_output=True, command="simulate")
    assert case.read_bytes() == before


OUTPUT_NAMES = st.sampled_from(
    ["out.png", "out.svg", "out.txt", "", ".", "sub/out.png", "case.toml", "out"]
)


@given(
    system=st.sampled_from([None, "mortar", "drogue", "rocket", "slug"]),
    json_output=st.booleans(),
    plot=st.one_of(st.none(), OUTPUT_NAMES),
    samples=st.one_of(st.none(), OUTPUT_NAMES),
    count=st.sampled_from(["4", "0", "-3", "x", "1e3"]),
)
def test_any_option_set_ends_cleanly(
    run_cli, tmp_path, system, json_output, plot, samples, count
):
    case = tmp_path / "case.toml"
    before = _write(case, copy.deepcopy(BASE))
    work = tmp_path / "work"
    work.mkdir(exist_ok=True)
    args = ["montecarlo", case, "-n", count]
    if system is not None:
        args += ["--system", system]
    if json_output:
        args.append("--json")
    for option, name in (("--plot", plot), ("--samples", samples)):
        if name is not None:
            args += [
                option,
                case if name == "case.toml" else work / name if name else name,
            ]
    listed = sorted(p.name for p in work.rglob("*"))
    status, out, err = run_cli(*args)
    _check_ending(status, out, err, json_output=json_output, command="montecarlo")
    assert case.read_bytes() == before
    if status == 2:
        assert sorted(p.name for p in work.rglob("*")) == listed, "written on refusal"
