"""The notebooks of ``notebooks/`` as pages of the site.

mkdocs-jupyter renders the notebooks that are among the site's files, and those are
read from ``docs/``; this hook adds ``notebooks/*.ipynb`` from where they are kept
(no copy, no symlink) as ``notebooks/<name>.ipynb``, before mkdocs-jupyter turns them
into pages. The pages show the committed outputs (``execute: false``): building the
site runs no kernel and needs no JAX. Their TeX is typeset by the MathJax the site
carries (``assets/mathjax/``, copied after the build from jupyter-server-mathjax, a
package of the docs extra), never fetched from the network.
"""

import shutil
from pathlib import Path

from mkdocs.plugins import event_priority
from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[2]


@event_priority(100)  # before mkdocs-jupyter's on_files (priority 0)
def on_files(files, config):
    # A File whose source folder is the repository root (not File.generated: the
    # file mkdocs-jupyter wraps must find its source through src_dir).
    for path in sorted((ROOT / "notebooks").glob("*.ipynb")):
        files.append(
            File(
                f"notebooks/{path.name}",
                src_dir=str(ROOT),
                dest_dir=config.site_dir,
                use_directory_urls=config.use_directory_urls,
            )
        )
    return files


#: Where the site carries MathJax (mkdocs.yml's custom_mathjax_url points here).
MATHJAX_DIR = "assets/mathjax"


#: The site's own MathJax configuration (``config/local/deployjax.js``, named in
#: mkdocs.yml's custom_mathjax_url after the combined configuration). Jupyter ships
#: MathJax with the STIX-Web fonts only: without this, the HTML-CSS output looks for
#: its default TeX fonts, finds none, and typesets with whatever fonts the system has
#: (accents adrift, fractions broken) or fails ("Math Processing Error"). Jupyter's
#: own pages configure it the same way.
MATHJAX_LOCAL_CONFIG = """\
MathJax.Hub.Config({
  "HTML-CSS": {
    availableFonts: [],
    preferredFont: null,
    webFont: "STIX-Web",
    imageFont: null
  },
  SVG: { font: "STIX-Web" }
});
MathJax.Ajax.loadComplete("[MathJax]/config/local/deployjax.js");
"""


def on_post_build(config):
    # MathJax 2.7 as Jupyter ships it (MathJax.js, its TeX input, HTML-CSS and SVG
    # outputs, the STIX-Web fonts, the Safe extension), about 12 MB.
    import jupyter_server_mathjax

    source = Path(jupyter_server_mathjax.__file__).parent / "static"
    target = Path(config.site_dir) / MATHJAX_DIR
    shutil.copytree(source, target, dirs_exist_ok=True)
    local = target / "config" / "local" / "deployjax.js"
    local.parent.mkdir(parents=True, exist_ok=True)
    local.write_text(MATHJAX_LOCAL_CONFIG, encoding="utf-8")
