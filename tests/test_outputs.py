"""Output options are checked before the work (exit 2, nothing written, no input
replaced), and a write that still fails is reported after the result (exit 1).

The refusals run the command line's ``main`` in this process (what they check
happens before any JAX work; a process of its own per case would add seconds of
imports each); tests/test_cli.py runs the installed console script for the exit
statuses a shell sees."""

import json
import os

import pytest
from helpers import run_deployjax, without_compile_notices

from deployjax import default_case_text
from deployjax.internal import OutputError, check_outputs, plot_formats


@pytest.fixture(scope="module")
def ground_test_record(tmp_path_factory):
    """A ground test record of the default case (CSV), made once."""
    path = tmp_path_factory.mktemp("record") / "record.csv"
    done = run_deployjax("ground-test", "--csv", path)
    assert done.returncode == 0, done.stderr
    return path.read_bytes()


@pytest.fixture
def files(tmp_path, ground_test_record):
    case = tmp_path / "case.toml"
    case.write_text(default_case_text())
    (tmp_path / "link.toml").symlink_to(case)
    (tmp_path / "a_file").write_text("not a directory")
    (tmp_path / "sub").mkdir()
    # A ground test record, under a name a plot could have.
    (tmp_path / "record.csv").write_bytes(ground_test_record)
    (tmp_path / "record.png").write_bytes(ground_test_record)
    return tmp_path


#: (command line with {d} for the directory, expected message), each refused
#: before any work: exit 2, nothing on stdout, nothing written.
REFUSED = [
    ("simulate --plot {d}/out.xyz", "cannot write a plot as 'xyz'"),
    ("simulate --plot {d}/plot", "a file without a suffix"),
    ("simulate --plot {d}/missing/p.png", "does not exist"),
    ("simulate --plot {d}/sub", "is a directory, not a file"),
    ("simulate {d}/case.toml --plot {d}/case.toml", "is an input of this command"),
    ("ground-test {d}/case.toml --csv {d}/case.toml", "is an input of this command"),
    ("ground-test {d}/case.toml --csv {d}/link.toml", "is an input of this command"),
    ("ground-test {d}/case.toml --csv {d}/sub/../case.toml", "is an input"),
    ("ground-test --csv {d}/x.png --plot {d}/x.png", "is also --plot's file"),
    ("fit {d}/case.toml {d}/record.png --plot {d}/record.png", "is an input"),
    ("montecarlo --samples {d}/sub --plot {d}/h.png", "is a directory, not a file"),
    ("montecarlo --samples {d}/s.png --plot {d}/s.png", "is also --plot's file"),
    ("optimize --plot {d}/c.unknown", "cannot write a plot"),
    ("trade --report {d}/a_file", "exists and is not a directory"),
    ("trade --report {d}/missing/report", "does not exist"),
    ("ground-test --sample-rate 1e9", "--sample-rate: must be > 0 and <= 100000 Hz"),
    ("ground-test --sample-rate -1", "--sample-rate"),
]


@pytest.mark.parametrize("command,message", REFUSED)
def test_bad_outputs_are_refused_before_the_work(files, run_cli, command, message):
    before = {p.name: p.read_bytes() for p in files.iterdir() if p.is_file()}
    status, stdout, stderr = run_cli(*command.format(d=files).split())
    assert status == 2, (status, stderr)
    assert message in stderr
    assert len(stderr.strip().splitlines()) == 1  # one line, no traceback
    assert stdout == ""
    after = {p.name: p.read_bytes() for p in files.iterdir() if p.is_file()}
    assert after == before  # nothing replaced, nothing new


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_write_that_fails_after_the_work_keeps_the_result():
    # /dev/full passes every check (it exists and is writable) and refuses data.
    done = run_deployjax("ground-test", "--json", "--csv", "/dev/full")
    assert done.returncode == 1, done.stderr
    assert json.loads(done.stdout)["status"] == "full_stretch"  # the result first
    assert without_compile_notices(done.stderr).strip().splitlines() == [
        "deployjax ground-test: error: --csv: could not write '/dev/full': "
        "No space left on device"
    ]


def test_check_outputs_in_python(tmp_path):
    case = tmp_path / "case.toml"
    case.write_text("x")
    check_outputs({"--plot": str(tmp_path / "p.svg"), "--csv": None}, plots=["--plot"])
    with pytest.raises(OutputError, match="--csv: .* is an input"):
        check_outputs({"--csv": str(case)}, inputs=[str(case), None])
    with pytest.raises(OutputError, match="--plot: .* is also --csv's file"):
        check_outputs(
            {"--csv": str(tmp_path / "o"), "--plot": str(tmp_path / "o")},
            plots=["--plot"],
        )
    # The plot formats are matplotlib's own list.
    assert {"png", "pdf", "svg"} <= set(plot_formats())
    assert "csv" not in plot_formats()
