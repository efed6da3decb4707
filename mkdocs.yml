site_name: deployjax
site_description: Differentiable design of parachute deployment systems (NASA TN D-5619) with JAX and diffrax
docs_dir: docs
strict: true
# The griffe extension of the API reference (not a page).
exclude_docs: |
  _griffe/
# With strict, a broken link or anchor between pages fails the build.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  # System fonts: the site loads nothing from the network.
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
  - Performance: performance.md
  - Verification: verification.md
  - Libraries: libraries.md
  - API reference: api.md
