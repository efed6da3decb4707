"""The command line: outputs, --help, and bad input (exit status 2, no traceback)."""

import json
import os
import re
import subprocess
import sys
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from helpers import (
    compile_notices,
    parameter_difference,
    run_deployjax,
    run_python,
    without_compile_notices,
    without_feedback,
    without_inflation,
)

from deployjax import (
    SYSTEMS,
    case_from_dict,
    case_to_dict,
    default_case,
    dumps_case,
    set_parameter,
    simulate,
)
from deployjax.internal import main

# A case with a mortar and no drogue or rocket table.
PEPP_CASE = resources.files("deployjax") / "cases" / "pepp_tmx1451.toml"

SIMULATE_KEYS = {
    "status",
    "deployment_time",
    "deployed_length",
    "rate_at_end",
    "vehicle_velocity_at_end",
    "min_tension",
    "min_tension_time",
    "line_stretch_time",
    "line_stretch_rate",
    "line_stretch_load",
    "snatch_load",
    "snatch_time",
    "snatch_event",
    "max_strain",
    "inflation_start_time",
    "fill_time",
    "opening_load",
    "opening_time",
    "opening_load_factor",
    "handbook_opening_load",
    "series",
}


CASE_COMMANDS = [
    "simulate",
    "sensitivities",
    "montecarlo",
    "optimize",
    "trade",
    "minimum",
]
ALL_COMMANDS = [*CASE_COMMANDS, "flight-velocity", "ground-test", "fit"]


@pytest.mark.parametrize("command", [[], *([c] for c in ALL_COMMANDS)])
def test_help(run_cli, command):
    status, stdout, _ = run_cli(*command, "--help")
    assert status == 0
    assert "usage: deployjax" in stdout
    if command == ["trade"]:  # every system, or a subset: no --system
        assert "--systems LIST" in stdout and "--system " not in stdout
    elif command in ([c] for c in CASE_COMMANDS):
        assert "--system" in stdout and "--json" in stdout
        # The parser's own list of systems (plain strings, built without JAX) is
        # the model's.
        choices = re.search(r"--system \{([\w,]+)\}", stdout).group(1)
        assert choices.split(",") == sorted(SYSTEMS)
    # A description or epilog is printed as written, a help string %-formatted:
    # "%%" where a "%" was meant slips through one and not the other.
    assert "%%" not in stdout and "%(" not in stdout


# What `deployjax ... --help` loads: the parser and nothing of JAX's, so that it
# answers at once (0.4 s on the 2-core machine, against 3-4 s before; the figure is
# benchmarks/first_answer.py's, not a timed test).
_HELP_PROBE = """
import runpy, sys
sys.argv = ["deployjax", *sys.argv[1:]]
try:
    runpy.run_module("deployjax", run_name="__main__")
except SystemExit as done:
    assert done.code == 0, done.code
heavy = ("jax", "jaxlib", "equinox", "diffrax", "numpy", "matplotlib")
print(",".join(sorted({m.split(".")[0] for m in sys.modules} & set(heavy))))
"""


@pytest.mark.parametrize("command", [[], ["trade"], ["montecarlo"]])
def test_help_loads_no_jax(command):
    done = run_python("-c", _HELP_PROBE, *command, "--help")
    assert done.returncode == 0, done.stderr[-3000:]
    *_, loaded = done.stdout.splitlines()
    assert loaded == ""


def test_the_console_script_prints_help():
    done = subprocess.run(
        ["deployjax", "--help"], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0 and "usage: deployjax" in done.stdout


def test_simulate_json(capsys):
    assert main(["simulate", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == SIMULATE_KEYS
    assert set(out["series"]) == {"t", "x", "rate", "vehicle_velocity", "tension"}
    result = simulate(default_case())
    assert out["status"] == "full_stretch"
    assert out["deployment_time"] == pytest.approx(
        float(result.deployment_time), rel=1e-12
    )
    assert out["min_tension"] == pytest.approx(float(result.min_tension), rel=1e-12)
    assert out["snatch_load"] == pytest.approx(float(result.snatch_load), rel=1e-12)
    series = out["series"]
    assert len({len(v) for v in series.values()}) == 1
    assert series["t"][0] == 0.0
    assert series["t"][-1] == pytest.approx(out["deployment_time"], rel=1e-12)
    assert series["x"][-1] == pytest.approx(42.0, rel=1e-9)
    assert np.all(np.diff(series["t"]) >= 0)
    assert min(series["tension"]) >= out["min_tension"] - 1e-9


def test_simulate_system_override_and_case_file(tmp_path, capsys):
    from deployjax import default_case_text

    path = tmp_path / "case.toml"
    path.write_text(default_case_text().replace("velocity = 450.0", "velocity = 300.0"))
    assert main(["simulate", str(path), "--system", "drogue", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    expected = simulate(set_parameter(default_case("drogue"), "flight.velocity", 300.0))
    assert out["deployment_time"] == pytest.approx(
        float(expected.deployment_time), rel=1e-12
    )


def test_simulate_text_and_plot(tmp_path, capsys):
    plot = tmp_path / "fig7.png"
    assert main(["simulate", "--plot", str(plot)]) == 0
    text = capsys.readouterr().out
    assert "status:" in text and "full_stretch" in text
    assert "lines go slack" in text  # the default mortar's tension goes negative
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert plot.stat().st_size > 20_000


def test_sensitivities_json(capsys):
    assert main(["sensitivities", "--json"]) == 0
    everything = json.loads(capsys.readouterr().out)
    assert set(everything) == {"status", "values", "sensitivities", "reason"}
    assert everything["status"] == "full_stretch" and everything["reason"] is None
    result = simulate(default_case())
    assert everything["values"] == {
        "deployment_time": float(result.deployment_time),
        "rate_at_end": float(result.rate_at_end),
        "min_tension": float(result.min_tension),
        # The default case has [snatch]: the elastic lines' results follow.
        "line_stretch_time": float(result.line_stretch_time),
        "line_stretch_load": float(result.line_stretch_load),
        "snatch_load": float(result.snatch_load),
        # And [inflation]: the opening load, its time and the fill time.
        "opening_load": float(result.opening_load),
        "opening_time": float(result.opening_time),
        "fill_time": float(result.fill_time),
    }
    out = everything["sensitivities"]
    assert set(out) == set(everything["values"])
    paths = set(out["deployment_time"])
    assert {
        "vehicle.mass",
        "parachute.sections[1].length",
        "mortar.ejection_velocity",
    } <= paths
    assert not any(p.startswith(("drogue.", "rocket.", "constraints.")) for p in paths)

    # Against a central difference of the plain simulation.
    def outputs(case):
        result = simulate(case)
        return {
            "deployment_time": result.deployment_time,
            "snatch_load": result.snatch_load,
        }

    fd = parameter_difference(outputs, default_case(), "mortar.ejection_velocity", 1e-4)
    for name in ("deployment_time", "snatch_load"):
        assert out[name]["mortar.ejection_velocity"] == pytest.approx(
            fd[name], rel=1e-4
        )


def test_sensitivities_table(capsys):
    assert main(["sensitivities"]) == 0
    text = capsys.readouterr().out
    lines = [
        line
        for line in text.splitlines()
        if line.startswith("mortar.ejection_velocity")
    ]
    assert len(lines) == 1
    # The normalized column is (p/|f|) df/dp, as the header says: the sign of the
    # raw derivative beside it in every cell, and the value from the JSON's (issue
    # 32: a negative output flipped it).
    assert "normalized sensitivity (p/|f|) df/dp" in text
    assert main(["sensitivities", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    cells = re.findall(r"([+-][0-9.]+) \[\s*([+-][0-9.e+-]+)\]", lines[0])
    outputs = list(out["values"])
    assert len(cells) == len(outputs)
    velocity = float(default_case().system.ejection_velocity)
    for name, (normalized, raw) in zip(outputs, cells, strict=True):
        derivative = out["sensitivities"][name]["mortar.ejection_velocity"]
        value = out["values"][name]
        assert float(raw) == pytest.approx(derivative, rel=1e-4, abs=1e-12)
        expected = velocity * derivative / abs(value) if value else 0.0
        assert float(normalized) == pytest.approx(expected, rel=1e-3, abs=1e-4)
        assert (float(normalized) >= 0) == (derivative >= 0) or abs(expected) < 1e-4


BAD_CASES = {
    "unknown key": ("mass = 800.0", "mas = 800.0", "vehicle"),
    "negative mass": ("mass = 800.0", "mass = -800.0", "vehicle.mass"),
    "string": ("velocity = 450.0", 'velocity = "fast"', "flight.velocity"),
    "nan": ("drag_area = 26.6", "drag_area = nan", "vehicle.drag_area"),
    "wake factor": ("wake_factor = 0.3", "wake_factor = 3.0", "bag.wake_factor"),
    "missing stroke": ("stroke = 0.6", "", "stroke"),
    "syntax": ("[bag]", "[bag", "TOML"),
    # rtol = 1 printed a vehicle speeding up from 450 to 648 m/s (issue 13, class 6).
    "loose rtol": (
        "time_limit = 20.0 ",
        "rtol = 1.0\ntime_limit = 20.0 ",
        "simulation.rtol: must be in [1e-14, 0.001], got 1.0",
    ),
}


@pytest.mark.parametrize("name", sorted(BAD_CASES))
def test_bad_case_file_exits_2(tmp_path, run_cli, name):
    from deployjax import default_case_text

    old, new, expected = BAD_CASES[name]
    text = default_case_text()
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    status, stdout, stderr = run_cli("simulate", path, "--json")
    assert status == 2
    assert expected in stderr and len(stderr.strip().splitlines()) == 1
    assert stdout == ""


def test_missing_file_and_bad_options_exit_2(tmp_path):
    done = run_deployjax("simulate", tmp_path / "nope.toml")
    assert done.returncode == 2 and "no such case file" in done.stderr
    done = run_deployjax("simulate", "--system", "catapult")
    assert done.returncode == 2 and "invalid choice" in done.stderr
    done = run_deployjax("simulate", "--plot", tmp_path / "no" / "dir" / "f.png")
    assert done.returncode == 2 and "--plot" in done.stderr
    assert "Traceback" not in done.stderr


def _case_file(tmp_path, *replacements, inflation: bool = True) -> str:
    """The default case file with ``replacements``; without its ``[inflation]``
    table (and the limit on it) when ``inflation`` is False."""
    from deployjax import default_case_text

    text = default_case_text()
    if not inflation:
        start = text.index("\n[inflation]") + 1
        text = text[:start] + text[text.index("\n[", start) + 1 :]
        text = re.sub(r"max_opening_load = .*\n( +#.*\n)?", "", text)
    for old, new in replacements:
        assert old in text
        text = text.replace(old, new, 1)
    path = tmp_path / "case.toml"
    path.write_text(text)
    return str(path)


#: Runs that end without a step: a rocket too weak to move the pack (a stall at
#: t = 0) and a solver that runs out of steps in the first segment.
ENDED_AT_START = {
    "stall": (
        ('system = "mortar"', 'system = "rocket"'),
        ("thrust = 3000.0", "thrust = 10.0"),
    ),
    "solver_failure": (("[simulation]", "[simulation]\nmax_steps = 3"),),
}


@pytest.mark.parametrize("status", sorted(ENDED_AT_START))
def test_runs_that_end_at_the_start_are_results(tmp_path, run_cli, status):
    # Without [inflation] (a run that never moves has none; test_inflation.py and
    # test_margins.py check the opening's results of runs that stop short).
    path = _case_file(tmp_path, *ENDED_AT_START[status], inflation=False)
    case_before = open(path).read()
    code, stdout, stderr = run_cli(
        "simulate", path, "--json", "--plot", tmp_path / "r.png"
    )
    assert code == 0, stderr
    out = json.loads(stdout)
    assert out["status"] == status and out["deployment_time"] == 0.0
    # The history is the one point where the run ended (its start).
    assert out["series"]["t"] == [0.0] and out["series"]["x"] == [0.0]
    assert out["series"]["tension"] == [out["min_tension"]]
    assert (tmp_path / "r.png").stat().st_size > 10_000
    code, stdout, _ = run_cli("simulate", path)
    assert code == 0 and f"status:               {status} (" in stdout
    assert "the run ended at t = 0" in stdout
    failed = "the values below are where the solver stopped" in stdout
    assert failed == (status == "solver_failure")
    # No derivatives of a run that never moved or whose solver failed: the
    # status and the reason instead, exit 1.
    code, stdout, stderr = run_cli("sensitivities", path, "--json")
    assert code == 1, stderr
    out = json.loads(stdout)
    assert out["status"] == status and out["sensitivities"] is None
    assert out["reason"]
    code, stdout, _ = run_cli("sensitivities", path)
    assert code == 1 and "no sensitivities:" in stdout
    assert open(path).read() == case_before


def test_ground_test_that_ends_at_the_start_is_a_result(tmp_path, run_cli):
    path = _case_file(tmp_path, *ENDED_AT_START["stall"])
    code, stdout, stderr = run_cli("ground-test", path, "--json")
    assert code == 0, stderr
    out = json.loads(stdout)
    assert out["status"] == "stall" and out["series"]["t"] == [0.0]


#: Numeric options out of their range: refused by name before any work (exit 2).
BAD_OPTIONS = [
    ("montecarlo --seed 9223372036854775808", "--seed"),
    ("montecarlo --seed -1", "--seed"),
    ("montecarlo -n 0", "-n"),
    ("montecarlo -n 1e3", "-n"),
    ("montecarlo -n 100000000000", "GiB"),
    ("montecarlo --chunk-size 0", "--chunk-size"),
    ("montecarlo --chunk-size 1000000", "--chunk-size"),
    ("minimum --grid 1", "--grid"),
    ("minimum --grid 3", "--grid"),
    ("minimum --grid 100000", "--grid"),
    ("optimize --max-iterations 0", "--max-iterations"),
    ("optimize --failure-probability 1e-9", "draws: 10000000000 surrogate draws"),
    ("optimize --failure-probability 0.1 --draws 99999999", "--draws"),
    ("trade --failure-probability 0.5 --seed -3", "--seed"),
    ("ground-test --sample-rate 0", "--sample-rate"),
    (
        "flight-velocity --ground-pack-weight 1e300 --flight-pack-weight 1e-300 "
        "--vehicle-weight 1e300 --ground-velocity 1e300 --ground-pressure 0 "
        "--flight-pressure 0 --bore-area 1e300 --stroke 1e300",
        "eq. (10) gives no finite velocity",
    ),
]


@pytest.mark.parametrize("command,message", BAD_OPTIONS)
def test_bad_numeric_options_exit_2(run_cli, command, message):
    status, stdout, stderr = run_cli(*command.split())
    assert status == 2, (status, stderr)
    assert message in stderr.strip().splitlines()[-1]  # the refusal, last
    assert stdout == ""


@pytest.mark.slow  # processes of their own: `pytest -m slow`, run by CI
def test_ctrl_c_exits_130_with_one_line_and_no_partial_output(tmp_path):
    # Issue 13, class 10: Ctrl-C printed a KeyboardInterrupt traceback. A long run
    # (3e6 samples, about a minute) interrupted after 8 s: exit 130, one line, and
    # none of its outputs (nor a temporary of them) exists.
    import signal
    import time

    # The command as a terminal runs it: a background job may inherit an ignored
    # SIGINT, so Python's own handler is installed first.
    start = (
        "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler)"
        "; from deployjax.internal import main; sys.exit(main(sys.argv[1:]))"
    )
    process = subprocess.Popen(
        [sys.executable, "-c", start, "montecarlo", "-n", "3000000"]
        + ["--samples", str(tmp_path / "s.csv"), "--plot", str(tmp_path / "p.png")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(8.0)
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=120)
    assert process.returncode == 130, err
    # (What it said while it worked comes first: its progress, a compile notice.)
    assert without_feedback(err).strip() == "deployjax montecarlo: interrupted"
    assert out == "" and list(tmp_path.iterdir()) == []


def test_an_interrupt_swallowed_by_a_callback_is_delivered_again():
    # A Ctrl-C that lands inside JAX's garbage-collection callback is only
    # "Exception ignored" by Python (seen in the test above: the run went on). The
    # command's unraisable hook sends it again, outside the callback; other
    # unraisable exceptions still go to the previous hook.
    program = """
import signal, sys, time
signal.signal(signal.SIGINT, signal.default_int_handler)
from types import SimpleNamespace
from deployjax.internal import deliver_swallowed_interrupts as _deliver_swallowed_interrupts
seen = []
hook = _deliver_swallowed_interrupts(seen.append)
other = SimpleNamespace(exc_type=ValueError, exc_value=ValueError("x"))
hook(other)
assert seen == [other]
hook(SimpleNamespace(exc_type=KeyboardInterrupt, exc_value=KeyboardInterrupt()))
try:
    time.sleep(30)
except KeyboardInterrupt:
    print("delivered")
"""
    done = run_python("-c", program, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "delivered"


def test_an_interrupted_write_leaves_no_partial_file(tmp_path):
    # Outputs are written under a temporary name and moved into place when
    # complete: a write interrupted half-way (Ctrl-C, or a failure) leaves nothing.
    from deployjax.internal import write_outputs as _write_outputs

    class Interrupted(BaseException):  # as KeyboardInterrupt, not an Exception
        pass

    def half_then_interrupt(path):
        with open(path, "w") as file:
            file.write("index,status\n0,")
        raise Interrupted

    def half_then_full_disk(path):
        with open(path, "w") as file:
            file.write("index,status\n0,")
        raise OSError(28, "No space left on device")

    with pytest.raises(Interrupted):
        _write_outputs("x", [("--csv", str(tmp_path / "a.csv"), half_then_interrupt)])
    assert list(tmp_path.iterdir()) == []
    status = _write_outputs(
        "x", [("--csv", str(tmp_path / "a.csv"), half_then_full_disk)]
    )
    assert status == 1 and list(tmp_path.iterdir()) == []
    # A folder output (--report) is complete or absent too; an existing one keeps
    # its other files, and a completed write replaces what it names.
    report = tmp_path / "report"
    report.mkdir()
    (report / "old.txt").write_text("kept")

    def folder(path):
        (Path(path) / "trade.md").write_text("# Trade study")
        (Path(path) / "trade.json").write_text("{}")

    assert _write_outputs("x", [("--report", str(report), folder)]) == 0
    assert sorted(p.name for p in report.iterdir()) == [
        "old.txt",
        "trade.json",
        "trade.md",
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]
    # A link keeps pointing where it did (its target is replaced), and a device
    # is written as it is, never replaced by a file (/dev/null stays a device).
    import stat

    target, link = tmp_path / "target.csv", tmp_path / "link.csv"
    target.write_text("old")
    link.symlink_to(target)

    def complete(path):
        Path(path).write_text("new")

    assert _write_outputs("x", [("--csv", str(link), complete)]) == 0
    assert link.is_symlink() and target.read_text() == "new"
    assert _write_outputs("x", [("--csv", "/dev/null", complete)]) == 0
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


@pytest.mark.slow  # processes of their own: `pytest -m slow`, run by CI
def test_a_damaged_cache_entry_is_replaced_once(tmp_path):
    # Issue 13, class 10: JAX warns about an entry it cannot read and never writes
    # over it, so the warning came back in every later run. Now: one warning (one
    # line), then the rebuilt entry is read silently.
    # The default case without [inflation]: the cache's mechanics, at half the
    # compile.
    case = tmp_path / "case.toml"
    case.write_text(
        dumps_case(case_from_dict(without_inflation(case_to_dict(default_case()))))
    )
    cache = tmp_path / "cache"

    def simulate_json():
        return run_deployjax(
            "simulate", case, "--json", env={"DEPLOYJAX_CACHE_DIR": str(cache)}
        )

    first = simulate_json()
    # An empty cache: the program is compiled, and the user is told so (issue 32).
    assert first.returncode == 0
    assert compile_notices(first.stderr) == [
        "deployjax: compiling the simulation (the first run with this structure of "
        "case; kept for the next runs) ...",
        "deployjax: the simulation compiled in",
    ]
    # A warm run loads it from the store and says nothing.
    warm = simulate_json()
    assert warm.returncode == 0 and warm.stderr == "" and warm.stdout == first.stdout
    entries = list(cache.glob("*-cache"))
    assert entries
    for entry in entries:
        entry.write_bytes(b"damaged")
    stderrs = []
    for _ in range(2):
        for stored in (cache / "exported").glob("*"):
            stored.unlink()  # so that the run reads JAX's cache, not deployjax's
        run = simulate_json()
        assert run.returncode == 0 and run.stdout == first.stdout
        assert len(compile_notices(run.stderr)) == 2  # traced again: said so
        stderrs.append(without_compile_notices(run.stderr))
    assert stderrs[0].count("\n") == 1 and "warning: a damaged entry" in stderrs[0]
    assert stderrs[1] == ""
    assert all(entry.stat().st_size > 1000 for entry in cache.glob("*-cache"))


#: Valid values of flight-velocity's required options (each replaced in turn).
FLIGHT_VELOCITY = {
    "--ground-pack-weight": "300",
    "--flight-pack-weight": "300",
    "--vehicle-weight": "8000",
    "--ground-velocity": "40",
    "--ground-pressure": "101325",
    "--flight-pressure": "300",
    "--bore-area": "0.07",
    "--stroke": "0.6",
}
#: Values no numeric option accepts.
#: ("-1": no option takes a negative value.)
NOT_NUMBERS = ("abc", "", "nan", "inf", "-inf", "1e999", "-1e999", "0x10", "1,5", "-1")


def _value_options():
    """(command, option) for every option of every command that takes a value
    other than a file name, read from the parser itself (a new option is fuzzed
    without editing this test)."""
    import argparse

    from deployjax.internal import cli_parser as _parser

    parser = _parser()
    commands = next(
        a for a in parser._actions if isinstance(a, argparse._SubParsersAction)
    )
    files = {"--plot", "--csv", "--samples", "--report"}
    for command, sub in commands.choices.items():
        for action in sub._actions:
            if not action.option_strings or action.nargs == 0:
                continue
            option = action.option_strings[-1]
            if option not in files and action.choices is None and option != "--help":
                yield command, option


def test_fuzz_every_value_option_with_bad_values(capsys):
    # Issue 13: no traceback for any input. Each value option of each command with
    # each non-number: exit 2 and one line naming the option, before any work.
    tried = 0
    for command, option in _value_options():
        base = [command]
        if command == "flight-velocity":
            base += [
                a for k, v in FLIGHT_VELOCITY.items() if k != option for a in (k, v)
            ]
        for value in NOT_NUMBERS:
            if option in ("--variable", "--sweep") and value == "abc":
                continue  # a name, not a number: refused below by its own rule
            try:
                status = main([*base, option, value])
            except SystemExit as exit_:  # argparse's own refusal
                status = exit_.code
            out, err = capsys.readouterr()
            lines = [line for line in err.splitlines() if not line.startswith(" ")]
            assert status == 2, (command, option, value, err)
            assert "Traceback" not in err and out == "", (command, option, value)
            assert option.lstrip("-") in lines[-1] or "--" not in option, (
                command,
                option,
                value,
                err,
            )
            tried += 1
    assert tried >= 200  # the options exist: the fuzz is not empty
    for args, message in (
        (["minimum", "--variable", "abc"], "--variable"),
        (["trade", "--sweep", "abc"], "--sweep"),
        (["simulate", "--system", "rockets"], "--system"),
        (["trade", "--system", "drogue"], "unrecognized arguments: --system"),
        (["trade", "--systems", "mortar,parachute"], "--systems: unknown system"),
        (["trade", "--systems", "mortar,mortar"], "--systems: a system named twice"),
        (
            ["trade", str(PEPP_CASE), "--systems", "mortar,rocket"],
            "--systems: the case has no [rocket] table",
        ),
    ):
        try:
            status = main(args)
        except SystemExit as exit_:
            status = exit_.code
        assert status == 2 and message in capsys.readouterr().err, args
