"""Execute every notebook in ``notebooks/``, fail on any cell error, and check a few
of its key numbers against independent values (run in the notebook's kernel after
its last cell; the notebooks themselves stay free of test code).

The notebooks are committed with their outputs (the repository's viewers and the
documentation site show them; the site does not execute them): a cheap test reads
them and fails if they were committed without outputs, with an error, or not run
from top to bottom in one kernel, and the execution test checks that the committed
outputs are of the kinds the notebook produces now, cell by cell. To refresh them
after changing a notebook or the package (a fresh kernel; no compilation cache, so
the printed compile times are a first run's; no timing metadata; one output per
stream, merged after the execution)::

    DEPLOYJAX_NO_CACHE=1 jupyter nbconvert --to notebook --execute --inplace \\
        --ExecutePreprocessor.record_timing=False \\
        --NotebookExporter.preprocessors=nbconvert.preprocessors.CoalesceStreamsPreprocessor \\
        notebooks/*.ipynb

The notebooks are run for real (with ``nbclient`` on the ``python3`` kernel, the
notebook's directory as working directory); nothing is skipped. When no ``python3``
kernel is registered, ``jupyter_client`` falls back on ipykernel's built-in kernel
spec (the running interpreter), so nothing needs to be installed with
``python -m ipykernel install``.
"""

import tomllib
from itertools import pairwise
from pathlib import Path

import nbformat
import pytest
from helpers import ROOT
from jupyter_client.kernelspec import KernelSpecManager, NoSuchKernel
from nbclient import NotebookClient

KERNEL_NAME = "python3"
CELL_TIMEOUT = 600  # seconds per cell
NOTEBOOK_DIR = ROOT / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))


@pytest.fixture(scope="module")
def kernel_name() -> str:
    """The kernel name, checked to resolve (registered, or ipykernel's own spec)."""
    try:
        KernelSpecManager().get_kernel_spec(KERNEL_NAME)
    except NoSuchKernel:  # pragma: no cover - only without ipykernel
        pytest.fail(
            f"no {KERNEL_NAME!r} Jupyter kernel: install ipykernel "
            "(pip install -e '.[test]')"
        )
    return KERNEL_NAME


def test_there_are_notebooks():
    assert NOTEBOOKS, f"no notebooks found in {NOTEBOOK_DIR}"


REFRESH = "refresh the outputs with the command in tests/test_notebooks.py"


def _code_cells(notebook) -> list:
    return [cell for cell in notebook.cells if cell.cell_type == "code"]


def _output_kinds(cell) -> set[str]:
    """What a cell shows: ``stdout``, the MIME types of its displays and results,
    ``error``. Not stderr (warnings depend on the machine and the versions)."""
    kinds = set()
    for output in cell.get("outputs", []):
        if output.output_type == "stream":
            if output.name == "stdout":
                kinds.add("stdout")
        elif output.output_type in ("display_data", "execute_result"):
            kinds.update(output.get("data", {}))
        else:
            kinds.add(output.output_type)
    return kinds


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_is_committed_with_outputs(path: Path):
    # Reads the committed file only (no kernel): the outputs of one run from top to
    # bottom, with figures, without errors or warnings.
    notebook = nbformat.read(path, as_version=4)
    cells = _code_cells(notebook)
    counts = [cell.execution_count for cell in cells]
    assert counts == list(range(1, len(cells) + 1)), (
        f"{path.name} was not run from top to bottom in one kernel (execution "
        f"counts {counts}): {REFRESH}"
    )
    outputs = [output for cell in cells for output in cell.get("outputs", [])]
    assert any("image/png" in output.get("data", {}) for output in outputs), (
        f"{path.name} has no figure (image/png output): {REFRESH}"
    )
    errors = [o for o in outputs if o.output_type == "error"]
    assert not errors, f"{path.name} has error outputs: {errors}"
    stderr = [
        output.text
        for output in outputs
        if output.output_type == "stream" and output.name == "stderr"
    ]
    assert not stderr, f"{path.name} has stderr outputs (warnings?): {stderr}"
    split = [
        i
        for i, cell in enumerate(cells)
        for a, b in pairwise(cell.outputs)
        if a.output_type == b.output_type == "stream" and a.name == b.name
    ]
    assert not split, f"{path.name}: streams in pieces in code cells {split}: {REFRESH}"
    timed = [i for i, cell in enumerate(cells) if "execution" in cell.metadata]
    assert not timed, f"{path.name}: timing metadata in code cells {timed}: {REFRESH}"


def _reference_mortar_minimum() -> float:
    """The default case's smallest ejection velocity with T_V >= 0, by brentq on
    the independent scipy model of tests/reference.py (not on deployjax)."""
    from conftest import DEFAULT_CASE
    from reference import reference_simulate
    from scipy.optimize import brentq

    case = tomllib.loads(DEFAULT_CASE.read_text())

    def min_tension(velocity):
        case["mortar"]["ejection_velocity"] = velocity
        return reference_simulate(case, "mortar")["min_tension"]

    return brentq(min_tension, 30.0, 60.0, xtol=1e-12, rtol=1e-12)


def _checks(name: str) -> str:
    """Assertions run in the notebook's kernel after its last cell, with the
    expected values computed here, independently of the notebook."""
    minimum = _reference_mortar_minimum()
    checks = {
        # The exact mortar minimum (strong vehicle: the reaction-load limit does not
        # move the T_V root) against the reference model's root (agreement 6e-9);
        # the optimizer's single-variable designs against the exact minima
        # (measured 1.2e-8 at worst); the trade's pick, as the report's Selection
        # says: the rocket is lighter for short deployment times (2 s here) and
        # produces a smaller reaction load.
        "design_optimization.ipynb": f"""
assert abs(minima["mortar"].value / {minimum!r} - 1) < 5e-8, minima["mortar"].value
for system in ("mortar", "drogue"):
    (value,) = designs[system].design.values()
    assert abs(value / minima[system].value - 1) < 1e-7, (system, value)
assert minima["drogue"].binding == "deployment_time"
assert study.recommended == "rocket", study.recommended
rocket, drogue = study.designs["rocket"], study.designs["drogue"]
assert rocket.objective < drogue.objective
assert rocket.reaction_load < drogue.reaction_load
assert all(r == "rocket" for r in dt.recommended), dt.recommended
""",
        # 2000 samples; the failure probability falls as the ejection velocity
        # rises (6 velocities, 2000 samples each, Wilson intervals); the robust
        # design is confirmed and needs more than the nominal minimum.
        "uncertainty.ipynb": f"""
assert result.samples == 2000
assert estimate[0] > estimate[-1] and estimate[-1] <= 0.05, estimate
assert check["verdict"] == "confirmed", check
assert check["ci95"][1] <= 0.05
assert v_robust > {minimum!r} * 1.02, v_robust
""",
        # Newton from the first-order sensitivities lands on the reference root
        # (two steps: 1e-4), and the vmapped sweep brackets it.
        "deployment_dynamics.ipynb": f"""
assert abs(v_newton - {minimum!r}) < 1e-3, v_newton
assert abs(v_req - {minimum!r}) < 0.5, v_req
assert status_name(results["mortar"].status) == "full_stretch"
assert float(results["mortar"].min_tension) < 0  # the default 38 m/s is too slow
""",
    }
    return checks[name]


@pytest.mark.slow  # four minutes on 2 cores: `pytest -m slow`, run by CI
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_executes(path: Path, kernel_name: str):
    notebook = nbformat.read(path, as_version=4)
    committed = [_output_kinds(cell) for cell in _code_cells(notebook)]
    client = NotebookClient(
        notebook,
        kernel_name=kernel_name,
        timeout=CELL_TIMEOUT,
        allow_errors=False,  # a cell error raises CellExecutionError
        resources={"metadata": {"path": str(path.parent)}},
    )
    # The checks run as one more cell, added to this in-memory copy only.
    notebook.cells.append(nbformat.v4.new_code_cell(_checks(path.name)))
    client.execute()

    code_cells = [cell for cell in notebook.cells if cell.cell_type == "code"]
    assert code_cells, f"{path.name} has no code cells"
    not_run = [i for i, cell in enumerate(code_cells) if cell.execution_count is None]
    assert not not_run, f"code cells {not_run} of {path.name} did not run"
    errors = [
        output
        for cell in code_cells
        for output in cell.get("outputs", [])
        if output.get("output_type") == "error"
    ]
    assert not errors, f"{path.name}: {errors}"
    # The committed outputs are of the kinds this run produced, cell by cell (the
    # values are not compared: timings, and last digits across machines, differ).
    executed = [_output_kinds(cell) for cell in code_cells[:-1]]
    differ = [
        (i, sorted(old), sorted(new))
        for i, (old, new) in enumerate(zip(committed, executed, strict=True))
        if old != new
    ]
    assert not differ, f"{path.name}: (cell, committed, now) {differ}: {REFRESH}"
