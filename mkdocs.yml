site_name: marl-mec
site_description: UAV-assisted mobile edge computing with data compression and UAV jitter, as single- and multi-agent RL environments and learners
repo_name: marl-mec
docs_dir: docs
strict: true
theme:
  name: material
  features: [navigation.sections, content.code.copy, search.highlight]
nav:
  - Home: index.md
  - The model: model.md
  - The two formulations: formulations.md
  - Step information: info.md
  - Learners: learners.md
  - BenchMARL and marl-eval: benchmarl.md
  - Runs and checkpoints: runs.md
  - Populations, batches, statistics: populations.md
  - Reproducing the paper: reproducing.md
  - Results: results.md
  - Performance: performance.md
  - Extending: extending.md
  - Changelog: changelog.md
  - Reference:
      - Configuration: configuration.md
      - Command line: cli.md
      - API: api.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            docstring_style: sphinx
            members_order: source
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
hooks:
  - docs/hooks.py
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true
extra_css:
  - stylesheets/extra.css
extra_javascript:
  - javascripts/mathjax.js
  - https://unpkg.com/mathjax@3/es5/tex-mml-chtml.js
exclude_docs: |
  hooks.py
