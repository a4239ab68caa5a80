site_name: qpsteer
site_description: Steering laws for redundant single-gimbal CMG arrays
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  _hooks.py
  _numbers.py
  _facts.py
theme:
  name: readthedocs
nav:
  - Home: index.md
  - Steps and simulations: simulation.md
  - Conventions: conventions.md
  - Arrays and failed gimbals: arrays.md
  - Reproducing the paper: paper.md
  - The steering laws: laws.md
  - Per-step QP steering: qp.md
  - Offline steering: offline.md
  - Batched laws: batch.md
  - Sweeps: sweeps.md
  - The atlas: atlas.md
  - Closed-loop attitude: attitude.md
  - Valk et al.'s runs: valk.md
  - Predictive steering: mpc.md
  - Inside Basilisk: basilisk.md
  - Flight code: codegen.md
  - Command line: cli.md
  - The interactive report: report.md
  - Notebooks: notebooks.md
  - Benchmarks: benchmarks.md
  - Reliability: reliability.md
  - Architecture: architecture.md
  - Development: development.md
  - API reference: api.md
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: false
            heading_level: 3
            merge_init_into_class: true
hooks:
  - docs/_hooks.py
validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: info
    unrecognized_links: warn
