site_name: basil-gp
site_description: Evolve compact, readable rule-list policies for Gymnasium tasks (BASIL) with DEAP and MAP-Elites.
site_url: https://basil-gp.github.io/basil-gp/
repo_url: https://github.com/basil-gp/basil-gp
repo_name: basil-gp/basil-gp
edit_uri: edit/main/docs/
copyright: MIT License, the basil-gp contributors

docs_dir: docs
exclude_docs: |
  hooks.py
  griffe_basil.py
hooks:
  - docs/hooks.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: green
      toggle:
        icon: material/weather-night
        name: Dark mode
    - scheme: slate
      primary: green
      toggle:
        icon: material/weather-sunny
        name: Light mode

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.inlinehilite
  - pymdownx.details
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocs-jupyter:
      execute: false
      include: ["*.ipynb"]
      include_source: true
      ignore_h1_titles: true
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/griffe_basil.py:BasilDocstrings
            docstring_style: google
            docstring_options:
              warn_missing_types: false
            docstring_section_style: list
            merge_init_into_class: true
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_symbol_type_heading: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Guides:
      - The policy language: language.md
      - How it searches: search.md
      - The engine: engine.md
      - The basil command: cli.md
      - Settings reference: reference.md
  - Tutorials:
      - Quickstart: notebooks/01_quickstart.ipynb
      - Hand-written policies: notebooks/02_hand_written_policies.ipynb
      - Scripting with DEAP: notebooks/03_deap_scripting.ipynb
      - Exploring an archive: notebooks/04_archive_exploration.ipynb
      - Custom tasks: notebooks/05_custom_tasks.ipynb
  - API reference:
      - Overview: api/index.md
      - Policies and the language: api/language.md
      - Tasks: api/tasks.md
      - Evaluation and the engine: api/engine.md
      - Search: api/search.md
      - Improvement: api/improve.md
      - Inspecting policies: api/inspect.md
      - Runs: api/run.md
      - Running at scale: api/parallel.md
      - Errors: api/errors.md
  - Changelog: changelog.md
