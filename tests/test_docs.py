"""The documentation site: it builds with ``mkdocs build --strict`` (every page, every
link and anchor between pages, every cross-reference of the API reference), the
notebooks are pages with their figures, and the README's links into ``docs/`` name
files that exist."""

import re

import pytest
from helpers import ROOT, run_python


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The site built from ``docs/`` into a temporary directory."""
    site_dir = tmp_path_factory.mktemp("site")
    # Material for MkDocs prints a notice about MkDocs 2 unless told not to.
    build = ["-m", "mkdocs", "build", "--strict", "--site-dir", site_dir]
    done = run_python(*build, cwd=ROOT, env={"NO_MKDOCS_2_WARNING": "1"}, timeout=300)
    assert done.returncode == 0, done.stderr
    return site_dir


def test_site_builds_strict(site):
    for page in ("index.html", "model/index.html", "api/index.html"):
        assert (site / page).is_file(), page


def test_notebooks_are_pages_with_their_outputs(site):
    # mkdocs-jupyter renders the committed outputs (docs/_hooks/notebooks.py): the
    # figures are embedded in the pages (the pages' CSS has data: images of its own).
    figure = re.compile(r'<img [^>]*src="data:image/png;base64,')
    notebooks = sorted((ROOT / "notebooks").glob("*.ipynb"))
    assert notebooks
    for path in notebooks:
        page = site / "notebooks" / path.stem / "index.html"
        assert page.is_file(), page
        assert figure.search(page.read_text(encoding="utf-8")), f"no figure in {page}"


def test_api_reference_has_every_public_name(site):
    html = (site / "api" / "index.html").read_text(encoding="utf-8")
    anchors = set(re.findall(r'id="([\w.]+)"', html))
    missing = []
    for package in ("deployjax", "optimize"):
        init = (ROOT / package / "__init__.pyi").read_text(encoding="utf-8")
        # The public names: `from ._module import name as name`.
        for name in re.findall(r"\b(\w+) as \1\b", init):
            if f"{package}.{name}" not in anchors:
                missing.append(f"{package}.{name}")
    assert not missing, f"public names without an entry (no docstring?): {missing}"


def test_readme_links_into_docs_exist():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    links = re.findall(r"\]\((docs/[^)#\s]*)(?:#[^)\s]*)?\)", readme)
    assert links, "the README links into docs/"
    missing = sorted({link for link in links if not (ROOT / link).is_file()})
    assert not missing, f"README links to missing files: {missing}"
