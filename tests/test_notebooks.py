"""Execute every notebook in ``notebooks/`` and fail on any cell error.

The notebooks are run for real (with ``nbclient`` on the ``python3`` kernel, the
notebook's directory as working directory); nothing is skipped. When no ``python3``
kernel is registered, ``jupyter_client`` falls back on ipykernel's built-in kernel
spec (the running interpreter), so nothing needs to be installed with
``python -m ipykernel install``.
"""

from pathlib import Path

import nbformat
import pytest
from jupyter_client.kernelspec import KernelSpecManager, NoSuchKernel
from nbclient import NotebookClient

KERNEL_NAME = "python3"
CELL_TIMEOUT = 600  # seconds per cell
NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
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


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_executes(path: Path, kernel_name: str):
    notebook = nbformat.read(path, as_version=4)
    client = NotebookClient(
        notebook,
        kernel_name=kernel_name,
        timeout=CELL_TIMEOUT,
        allow_errors=False,  # a cell error raises CellExecutionError
        resources={"metadata": {"path": str(path.parent)}},
    )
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
