site_name: dqjax
site_description: Rigid-body poses as unit dual quaternions in JAX, and pose filters that choose their own bandwidths.
docs_dir: docs
strict: true
exclude_docs: |
  hooks.py
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
hooks:
  - docs/hooks.py
plugins:
  - search
  - mkdocs-jupyter:
      include: ["*.ipynb"]
      execute: false
      include_source: true
      cache: false
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            heading_level: 2
            show_signature_annotations: false
            separate_signature: true
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Guide:
      - The user's guide (README): guide.md
      - How the default chooses: default.md
      - How sure each pose is: covariance.md
      - The command line: cli.md
  - Notebooks:
      - Quickstart: notebooks/01_quickstart.ipynb
      - Reproducing the paper: notebooks/02_reproduce_paper.ipynb
      - Learning hyperparameters: notebooks/03_learn_hyperparameters.ipynb
      - Batches and real data: notebooks/04_batch_and_real_data.ipynb
      - How sure each pose is: notebooks/05_covariance.ipynb
  - API reference:
      - smooth: api/smooth.md
      - online: api/online.md
      - filters: api/filters.md
      - chooser (the default's evidence and decision): api/chooser.md
      - geometry: api/geometry.md
      - tune: api/tune.md
      - io: api/io.md
      - metrics, plot, samples, synthetic: api/tools.md
      - engine: api/engine.md
      - fits: api/fits.md
  - Architecture: architecture.md
  - The paper: paper.md
