site_name: gluedose
site_description: Glue (resin) dosing control for particleboard lines
docs_dir: docs
exclude_docs: |
  generated/*.md
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - search.highlight
    - content.code.copy
markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [docs]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              - scripts/griffe_rst.py:RstToMarkdown
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Getting started: index.md
  - Concepts: concepts.md
  - Commissioning guide: commissioning.md
  - Runtime reference: runtime.md
  - The line on the runtime: line.md
  - Command line: cli.md
  - Historian: historian.md
  - Web HMI: hmi.md
  - Security: security.md
  - Controller kinds:
      - Kinds, rules and results: controllers/index.md
      - improved: controllers/improved.md
  - The paper reproduced: paper.md
  - Speed: speed.md
  - Design notes: design.md
  - API reference:
      - gluedose: api/gluedose.md
      - controllers: api/controllers.md
      - controller kinds: api/kinds.md
      - plants: api/plants.md
      - signals: api/signals.md
      - simulation: api/simulation.md
      - metrics: api/metrics.md
      - identification: api/identification.md
      - experiments: api/experiments.md
      - line: api/line.md
      - blocks: api/blocks.md
      - runtime: api/runtime.md
      - historian: api/historian.md
      - security: api/security.md
      - hmi: api/hmi.md
      - checks and errors: api/checks.md
