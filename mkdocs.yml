site_name: optuna-cmfbo
site_description: Curriculum-based Multi-Fidelity Bayesian Optimization (CMFBO) for Optuna
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  hooks/
theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections
nav:
  - Home: index.md
  - Using it:
      - Samplers and helpers: sampler.md
      - Trial attributes: attributes.md
      - Dashboard and figures: dashboard.md
      - Commands: commands.md
      - Comparing samplers: compare.md
      - Several machines: cluster.md
      - Objectives and presets: objectives.md
  - How it works:
      - Algorithm: algorithm.md
      - PPO trainer: ppo.md
      - Morphology task: morphology.md
      - DeepMimic task: deepmimic.md
  - Results:
      - Status of the figures: status.md
      - Race against other optimizers: race.md
      - "Sampler comparison: morphology, bench": compare_results.md
      - "Sampler comparison: DeepMimic walk, bench": compare_results_deepmimic.md
  - API reference: api.md
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
  not_found: warn
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
hooks:
  - docs/hooks/docstrings.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_if_no_docstring: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
