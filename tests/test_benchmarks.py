"""The benchmarks still run: every script of ``benchmarks/`` in its ``--quick`` mode
(every section, smallest sizes, one repeat, the caches this process inherits), in a
subprocess as a user runs it, printing its figures and writing nothing into the
repository. All on one xdist worker: they time things, and run subprocesses of
their own."""

import importlib.util
import json
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "benchmarks"

pytestmark = pytest.mark.xdist_group("benchmarks")

#: A figure that each section of ``run.py`` prints (its first row, or its own).
SECTION_FIGURES = {
    "latency": "simulate latency, compiled (default case)",
    "cold_start": "stage (in process, JAX's cache): trace_and_lower",
    "throughput": "batch throughput, 1,000 samples",
    "scipy": "accuracy p95 vs DOP853 1e-12: deployjax | scipy",
    "gradient": "value-and-gradient / value, forward mode (1 variable)",
    "end_to_end": "`deployjax trade`, warm (quick run)",
    "memory": "peak RSS, `deployjax montecarlo -n 2,048`",
    "flops": "compute-bound floor",
    "levers": "lever: max_steps 64, chunk 1024",
}


def _files() -> dict[str, tuple[int, int]]:
    """(mtime, size) of every file of benchmarks/ (but the bytecode)."""
    return {
        str(path.relative_to(ROOT)): (path.stat().st_mtime_ns, path.stat().st_size)
        for path in BENCHMARKS.rglob("*")
        if path.is_file() and "__pycache__" not in path.parts
    }


def _run(script: str, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """``python benchmarks/SCRIPT ARGS`` from the repository root, in this
    process's environment; checks that it wrote nothing into benchmarks/."""
    before = _files()
    done = subprocess.run(
        [sys.executable, str(BENCHMARKS / script), *args],
        cwd=ROOT,
        env=dict(os.environ),
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert _files() == before, "the quick run wrote into benchmarks/"
    return done


def _report(done: subprocess.CompletedProcess) -> str:
    return f"exit {done.returncode}\n{done.stdout[-4000:]}\n{done.stderr[-6000:]}"


@pytest.fixture(scope="module")
def runner():
    """``run.py --quick``: every section, in one process (one import of JAX and
    deployjax for all of them)."""
    return _run("run.py", "--quick", timeout=1800)


@pytest.mark.slow  # `pytest -m slow`, run by CI
def test_runner_exits_cleanly(runner):
    assert runner.returncode == 0, _report(runner)
    assert "deployjax benchmarks (--quick)" in runner.stdout
    assert "no results written" in runner.stderr


@pytest.mark.slow
@pytest.mark.parametrize("section", SECTION_FIGURES)
def test_runner_section(runner, section):
    assert f"{section} failed" not in runner.stderr, _report(runner)
    assert f"{section} done in" in runner.stderr, _report(runner)
    assert SECTION_FIGURES[section] in runner.stdout, _report(runner)


def test_section_alone():
    # Each section module runs alone (the runner with --only).
    done = _run("latency.py", "--quick")
    assert done.returncode == 0, _report(done)
    assert SECTION_FIGURES["latency"] in done.stdout, _report(done)
    assert "cold_start" not in done.stderr


@pytest.mark.slow  # `pytest -m slow`, run by CI
def test_first_answer():
    done = _run("first_answer.py", "--quick", timeout=900)
    assert done.returncode == 0, _report(done)
    for figure in (
        "deployjax --help, warm cache",
        "deployjax minimum --system mortar --json, warm cache",
        "deployjax montecarlo -n 1024 --json, warm cache",
        "its simulation rate (compilation excluded), warm",
        "first minimum_design() in a fresh process, warm cache",
    ):
        assert figure in done.stdout, _report(done)
    if importlib.util.find_spec("aerosandbox") is None:
        assert "aerosandbox is not installed" in done.stderr, _report(done)
    else:
        assert "answers (m/s): deployjax vs AeroSandbox" in done.stdout, _report(done)


def test_peer():
    done = _run("peer_aerosandbox.py", "--quick")
    assert done.returncode == 0, _report(done)
    out = json.loads(done.stdout.strip().splitlines()[-1])
    if importlib.util.find_spec("aerosandbox") is None:
        assert out == {"skipped": "aerosandbox is not installed"}
        assert "aerosandbox is not installed" in done.stderr
    else:
        assert 30.0 < out["value"] < 60.0, out


@pytest.mark.slow  # `pytest -m slow`, run by CI
def test_optimizer_peer(tmp_path):
    # IPOPT (through CasADi, the benchmarks extra) on the drogue's design problem.
    out = tmp_path / "peer.json"
    done = _run("optimizer_peer.py", "--systems", "drogue", "--json", str(out))
    if importlib.util.find_spec("casadi") is None:
        assert done.returncode == 1, _report(done)
        assert json.loads(done.stdout.strip()) == {"skipped": "casadi is not installed"}
        return
    assert done.returncode == 0, _report(done)
    (row,) = json.loads(out.read_text())["rows"]
    ours, peer = row["deployjax"], row["ipopt"]
    assert ours["feasible"] and peer["feasible"] and peer["status"] == "Solve_Succeeded"
    # Both at the exact minimum (measured 1e-8 and 4e-9).
    assert ours["relative_error"] < 1e-7 and peer["relative_error"] < 1e-6
    # Measured 7 against 8: the bound is twice IPOPT's.
    assert ours["evaluations"] <= 2 * peer["evaluations"], row
    assert "drogue" in done.stdout


def test_classic():
    done = _run("classic.py", "--quick")
    assert done.returncode == 0, _report(done)
    out = json.loads(done.stdout.strip().splitlines()[-1])
    for name in ("classic_simulate", "reference_simulate"):
        assert out[name]["status"] == "full_stretch", out
        assert out[name]["median_s"] > 0.0


def test_summary():
    done = _run("summary.py", "--quick")
    assert done.returncode == 0, _report(done)
    assert "figure" in done.stdout, _report(done)


def _module(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_scipy_reference_is_the_tests_reference():
    # benchmarks/_scipy_reference.py is a copy of tests/reference.py's model: the
    # two answer alike (the benchmark's figures are against the tests' reference).
    copy = _module("_benchmarks_scipy_reference", BENCHMARKS / "_scipy_reference.py")
    original = _module("_tests_reference", ROOT / "tests" / "reference.py")
    case = tomllib.loads((ROOT / "deployjax" / "cases" / "default.toml").read_text())
    assert copy.TENSION_GRID == original.TENSION_GRID
    for system in ("mortar", "drogue", "rocket"):
        ours, theirs = (
            module.reference_simulate(case, system, rtol=1e-8, atol=1e-8)
            for module in (copy, original)
        )
        for key in ("status", "deployment_time", "min_tension", "rate_at_end"):
            assert ours[key] == theirs[key], (system, key)


# ------------------------------------------------------------ mutation testing
# benchmarks/mutation.py runs for hours (docs/mutation.md); what can go stale
# without a run is checked here: its groups, operators and the equivalent mutants.


def test_mutation_groups_name_existing_modules_and_tests():
    mutation = _module("_benchmarks_mutation", BENCHMARKS / "mutation.py")
    config = mutation.load_config()
    mutated = [module for group in config["group"] for module in group["modules"]]
    assert len(mutated) == len(set(mutated)), "a module is mutated by two groups"
    for group in config["group"]:
        for path in (*group["modules"], *group["tests"]):
            assert (ROOT / path.split("::")[0]).is_file(), (group["name"], path)
    for pattern in config["operators"]:
        re.compile(pattern)
    # The modules the issue names: the physics, the failure rules, the margins.
    for module in (
        "deployjax/_engine/tracking.py",
        "deployjax/_model/dynamics.py",
        "deployjax/_studies/failure.py",
        "optimize/_constraints.py",
    ):
        assert module in mutated


def test_equivalent_mutants_point_at_lines_that_exist():
    """Each mutant judged equivalent names its module and a line of it as written
    today, with a reason; a changed line must be judged again."""
    mutation = _module("_benchmarks_mutation", BENCHMARKS / "mutation.py")
    for entry in mutation._equivalents():
        assert {"module", "operator", "line", "why"} <= set(entry), entry
        assert set(entry) <= {"module", "operator", "line", "mutant", "why"}, entry
        assert len(entry["why"]) > 20, entry
        re.compile(entry["operator"])
        lines = [
            line.strip() for line in (ROOT / entry["module"]).read_text().splitlines()
        ]
        assert entry["line"].strip() in lines, entry
        assert entry.get("mutant", "x").strip() not in lines, entry


def test_mutation_kill_rate_interval():
    """The report's 95 % Wilson interval: 5 of 20 gives [0.1119, 0.4687]."""
    mutation = _module("_benchmarks_mutation", BENCHMARKS / "mutation.py")
    low, high = mutation.wilson(5, 20)
    assert low == pytest.approx(0.1119, abs=5e-5) and high == pytest.approx(
        0.4687, abs=5e-5
    )
    assert mutation.wilson(0, 0) == (0.0, 1.0)
