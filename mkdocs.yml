site_name: evalkit
site_description: NAVSIM-style pseudo-closed-loop evaluation of driving planners (EPDMS) on highway-env worlds
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
exclude_docs: |
  _hooks/
hooks:
  - docs/_hooks/source_tree.py
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          # the source laid out as the installed package (docs/_hooks/source_tree.py)
          paths: [.docs-src]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: false
            show_root_toc_entry: false
            members_order: source
            filters: ["!^_"]
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Writing and porting an agent: agents.md
  - The metrics: metrics.md
  - The protocol and its modes: protocol.md
  - Scenarios and your own data: scenarios.md
  - Results files: results.md
  - Comparing runs: compare.md
  - Sweeps and scale-out: sweeps.md
  - Validity: validity.md
  - GeoWAM: geowam.md
  - Performance: performance.md
  - Architecture: architecture.md
  - The EPDMS specification: spec.md
  - Dependencies: dependencies.md
  - API reference:
      - Metrics: reference/metrics.md
      - Scenarios: reference/scenarios.md
      - Agents: reference/agents.md
      - Configuration and runs: reference/running.md
      - Results: reference/results.md
      - Analysis: reference/analysis.md
