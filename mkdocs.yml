site_name: deployjax
site_description: Differentiable design of parachute deployment systems (NASA TN D-5619) with JAX and diffrax
docs_dir: docs
strict: true
# The griffe extension of the API reference and the hook (not pages).
exclude_docs: |
  _griffe/
  _hooks/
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
  # System fonts: the site loads nothing from the network (but MathJax on the
  # notebook pages, below).
  font: false
  features:
    - navigation.sections
    - content.code.copy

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
      # The notebooks' TeX, typeset in the browser (MathJax 2, what nbconvert's
      # template configures): the one thing the site loads from the network, on
      # the notebook pages only (offline, their TeX stays as written).
      custom_mathjax_url: "https://cdnjs.cloudflare.com/ajax/libs/mathjax/2.7.7/latest.js?config=TeX-AMS_CHTML-full,Safe"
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
  - Verification: verification.md
  - Mutation testing: mutation.md
  - Libraries: libraries.md
  - Internals: internals.md
  - Notebooks:
      - Deployment dynamics: notebooks/deployment_dynamics.ipynb
      - Design optimization: notebooks/design_optimization.ipynb
      - Uncertainty: notebooks/uncertainty.ipynb
  - API reference: api.md
