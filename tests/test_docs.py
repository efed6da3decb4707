"""The documentation site: it builds with ``mkdocs build --strict`` (every page, every
link and anchor between pages, every cross-reference of the API reference), the
notebooks are pages with their figures, and the README's links into ``docs/`` name
files that exist."""

import re
from pathlib import Path
from urllib.parse import unquote, urlsplit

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


def _pages(site: Path) -> dict[Path, str]:
    return {page: page.read_text(encoding="utf-8") for page in site.rglob("*.html")}


#: A script, stylesheet, image or frame a page loads: (tag, URL).
_LOADED = re.compile(r'<(script|link|img|iframe)\b[^>]*?\b(?:src|href)="([^"]+)"')


def test_the_site_loads_nothing_from_the_network(site):
    # Offline (an air-gapped machine), every page renders as online: no script,
    # style sheet, font or image from another host. The notebooks' MathJax is the
    # copy the site carries.
    external = [
        (str(page.relative_to(site)), tag, url)
        for page, text in _pages(site).items()
        for tag, url in _LOADED.findall(text)
        if re.match(r"(https?:)?//", url)
    ]
    assert external == []
    for page, text in _pages(site).items():
        if page.parts[-3] == "notebooks":
            (mathjax,) = re.findall(r'<script src="([^"]*MathJax\.js)[?"]', text)
            assert (page.parent / mathjax).resolve().is_file(), page


def test_the_notebooks_math_uses_fonts_the_site_carries(site):
    # MathJax's HTML-CSS output typesets with its web font: the site carries
    # Jupyter's copy, whose only web font is STIX-Web. Each configuration file a
    # notebook page names must exist, and the font that the site's own
    # configuration names must be there for both outputs (else the math comes out
    # in the system's fonts with its accents adrift, or as "Math Processing Error",
    # as seen in headless Chromium before the configuration was added).
    mathjax = site / "assets" / "mathjax"
    for page, text in _pages(site).items():
        if page.parts[-3] != "notebooks":
            continue
        (query,) = re.findall(r'<script src="[^"]*MathJax\.js\?config=([^"]+)"', text)
        names = query.split(",")
        assert "local/deployjax" in names, (page, names)
        for name in names:
            assert (mathjax / "config" / f"{name}.js").is_file(), (page, name)
    local = (mathjax / "config" / "local" / "deployjax.js").read_text()
    fonts = set(re.findall(r'(?:webFont|font):\s*"([^"]+)"', local))
    assert fonts, local
    for font in fonts:
        for output in ("HTML-CSS", "SVG"):
            assert (mathjax / "jax" / "output" / output / "fonts" / font).is_dir(), (
                output,
                font,
            )


def test_every_internal_anchor_exists(site):
    # mkdocs's own check covers the links written in docs/; this one covers the
    # built pages as they are, the notebooks' tables of contents included.
    pages = _pages(site)
    ids = {
        page.resolve(): set(re.findall(r'\bid="([^"]+)"', text))
        for page, text in pages.items()
    }
    dead = []
    for page, text in pages.items():
        for url in re.findall(r'<a\b[^>]*?\bhref="([^"]+)"', text):
            parts = urlsplit(url)
            if parts.scheme or parts.netloc or not parts.fragment:
                continue
            target = page.parent / unquote(parts.path) if parts.path else page
            if target.is_dir():
                target = target / "index.html"
            target = target.resolve()
            if target in ids and unquote(parts.fragment) not in ids[target]:
                dead.append(f"{page.relative_to(site)}: {url}")
            elif target not in ids and target.suffix == ".html":
                dead.append(f"{page.relative_to(site)}: {url} (no page)")
    assert dead == []


@pytest.mark.parametrize(
    "page,figure",
    [
        ("design", "trade-designs.png"),
        ("design", "trade-weights.png"),
        ("flight-test", "pepp-flight.png"),
        ("uncertainty", "failure-probability.png"),
        ("model", "opening-loads.png"),
    ],
)
def test_the_pages_show_their_figures(site, page, figure):
    # The figures docs/_scripts/figures.py (and studies/opening_loads.py) make, in
    # the pages that discuss them, as files of the site.
    html = (site / page / "index.html").read_text(encoding="utf-8")
    (source,) = re.findall(rf'<img [^>]*src="([^"]*{re.escape(figure)})"', html)
    path = (site / page / source).resolve()
    assert path.is_file() and path.stat().st_size > 20_000, path
