site_name: cce-rl
site_description: Confidence-Controlled Exploration (CCE) as Gymnasium wrappers
docs_dir: docs
site_dir: site
exclude_docs: |
  _griffe/
theme:
  name: material
  font: false
  features:
    - content.code.copy
    - navigation.sections
    - navigation.top
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          # cce_envs lives in the folder envs/ (pyproject's package-dir), which griffe cannot
          # find by name; docs/_griffe/packages/cce_envs is a link to it.
          paths: [., docs/_griffe/packages]
          options:
            extensions:
              - docs/_griffe/rst_markup.py:ReSTMarkup
            docstring_style: google
            members_order: source
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
validation:
  omitted_files: info
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Choosing k0 and alpha: choosing-k0-alpha.md
  - Environments: environments.md
  - Training scripts:
      - REINFORCE: scripts/reinforce.md
      - PPO: scripts/ppo.md
      - SAC: scripts/sac.md
      - CCE in CleanRL's PPO: cleanrl-recipe.md
  - Stable-Baselines3: sb3.md
  - Reproducing the paper: reproducing.md
  - Results:
      - Results: results.md
      - Every comparison: results-details.md
      - Deviations from the paper: deviations.md
      - Learning suite: learning_suite.md
      - Stable-Baselines3 learning suite: sb3_learning_suite.md
      - PointMaze selection: pointmaze_selection.md
      - Pre-registration, third round: preregistration-round3.md
      - Beyond the paper: beyond-the-paper.md
      - Pre-registration, beyond the paper: preregistration-beyond-the-paper.md
      - Pre-registration, parallel envs: preregistration-vector-envs.md
  - Performance: performance.md
  - Development:
      - Development: development.md
      - Architecture: architecture.md
  - API reference:
      - cce_wrappers: api/cce_wrappers.md
      - cce_envs: api/cce_envs.md
      - cce_sb3: api/cce_sb3.md
      - cce_deploy: api/deploy.md
      - cce_experiments.formats: api/formats.md
