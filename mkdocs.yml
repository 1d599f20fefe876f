site_name: tolsynth
site_description: Guaranteed instrument-error tolerances for strapdown INS
docs_dir: docs
site_dir: site
strict: true
hooks:
  - docs/hooks.py
exclude_docs: |
  hooks.py
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.snippets:
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 3
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            docstring_options:
              warn_unknown_params: false
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - The demo, step by step: tutorials/demo.md
      - Your own flights and ADS-B: tutorials/own-flights.md
      - Spec sheets, tighten and compare: tutorials/spec-sheets.md
      - Random errors: tutorials/random-errors.md
      - Out-of-sample risk: tutorials/risk.md
      - Example scripts: tutorials/examples.md
      - Clusters: tutorials/clusters.md
  - Reference:
      - Command line: reference/cli.md
      - The problem file: reference/problem-file.md
      - Outputs: reference/outputs.md
      - Python API: reference/api.md
  - Physics:
      - Conventions and units: physics/conventions.md
      - The error model: physics/error-model.md
      - The three problems: physics/problems.md
      - Verification with the nonlinear INS: physics/verification.md
      - Measured accuracy: physics/accuracy.md
  - Design:
      - Layers and where a change goes: design/layers.md
      - Performance: design/performance.md
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
