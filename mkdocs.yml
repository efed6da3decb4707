site_name: deployjax
site_description: Differentiable design of parachute deployment systems (NASA TN D-5619) with JAX and diffrax
docs_dir: docs
strict: true
# The griffe extension of the API reference, the hook and the figures script (not pages).
exclude_docs: |
  _griffe/
  _hooks/
  _scripts/
# The notebooks are pages read from notebooks/ (docs/_hooks/notebooks.py).
hooks:
  - docs/_hooks/notebooks.py
watch:
  - notebooks
# With strict, a broken link or anchor between pages fails the build.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  # System fonts: the site loads nothing from the network (MathJax is shipped with
  # it, below; tests/test_docs.py checks every page).
  font: false
  features:
    - navigation.sections
    - content.code.copy

# Code blocks wrap their long lines (docs/stylesheets/extra.css).
extra_css:
  - stylesheets/extra.css

markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences

plugins:
  - search
  # The notebooks with their committed outputs (nothing is executed).
  - mkdocs-jupyter:
      include: ["notebooks/*.ipynb"]
      execute: false
      # Page titles from the nav (a title from an H1 loses its `code`).
      ignore_h1_titles: true
      # No .cache/ written into the checkout by every build.
      cache: false
      # The notebooks' TeX, typeset in the browser by MathJax 2 (what nbconvert's
      # template configures), from the copy the site carries: jupyter-server-mathjax's
      # (the docs extra), copied to assets/mathjax/ by docs/_hooks/notebooks.py, so
      # that the pages render offline. Relative to a notebook's page
      # (notebooks/<name>/index.html).
      custom_mathjax_url: "../../assets/mathjax/MathJax.js?config=TeX-AMS-MML_HTMLorMML-full,Safe,local/deployjax"
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          # The packages' source in this checkout, read by griffe's static analysis
          # (nothing is imported: building the reference needs no JAX).
          paths: [.]
          options:
            docstring_style: google
            extensions:
              # `from ._module import name as name` in __init__.py: a public name.
              - griffe_public_redundant_aliases
              # `#:` comments above constants and class attributes: their docstrings
              # (the path is relative to the directory mkdocs runs in: the root).
              - docs/_griffe/attribute_comments.py:AttributeComments
            docstring_options:
              # Unannotated parameters are described in the docstring text.
              warn_missing_types: false
              # A Returns section is one description, not a list of named values.
              returns_multiple_items: false
            show_source: false
            show_root_heading: true
            show_submodules: false
            members_order: alphabetical
            filters: public
            show_signature_annotations: false
            separate_signature: true
            merge_init_into_class: true
            heading_level: 2

nav:
  - Home: index.md
  - The model: model.md
  - Case files: cases.md
  - Command line: cli.md
  - Design: design.md
  - Uncertainty: uncertainty.md
  - Ground tests: ground-test.md
  - Flight test: flight-test.md
  - Performance: performance.md
  - Performance history: performance-history.md
  - Verification: verification.md
  - Mutation testing: mutation.md
  - Libraries: libraries.md
  - Internals: internals.md
  - Notebooks:
      - Deployment dynamics: notebooks/deployment_dynamics.ipynb
      - Design optimization: notebooks/design_optimization.ipynb
      - Uncertainty: notebooks/uncertainty.ipynb
  - API reference: api.md
