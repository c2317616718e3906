site_name: fastslow
site_description: TorchRL components for agents that think fast (model-based SAC) and slow (CEM planning).
docs_dir: docs
strict: true
not_in_nav: |
  results/*.md
  results/**/*.md
theme:
  name: material
  font: false          # no web fonts: the docs build and render offline
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Overview: index.md
  - Architecture: architecture.md
  - Quickstart: quickstart.md
  - Recipes: recipes.md
  - Environments and dynamics shifts: environments.md
  - Dynamics model: model.md
  - Planner: planner.md
  - Model-based SAC: sac.md
  - Fast–slow agent: fast_slow.md
  - 'Tutorial: compose it yourself': tutorial.md
  - Reproducing the paper: experiments.md
  - Results: results.md
  - Performance: performance.md
  - Runs and logging: runs.md
  - Reliability: reliability.md
  - Glossary: glossary.md
  - API reference: api.md
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            separate_signature: true
            show_signature_annotations: true
markdown_extensions:
  - admonition
  - def_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
