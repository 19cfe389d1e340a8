# Documentation site: `mkdocs build --strict` (CI, warnings are errors) or `mkdocs serve`.
# Pages: docs/*.md as they are (GitHub renders the same files), the repository's README,
# RESULTS, BENCHMARKS, CHANGELOG and CONTRIBUTING through scripts/mkdocs_hooks.py, and an API
# reference generated from the docstrings (docs/api/). Needs the [docs] extra.
site_name: rolling-env
site_description: Gymnasium environments for a sphere rolling on objects known only as point clouds
docs_dir: docs
site_dir: site  # git-ignored
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    scheme: default
hooks:
  - scripts/mkdocs_hooks.py
nav:
  - Home: index.md
  - Guide:
      - Geometry: geometry.md
      - Architecture: architecture.md
      - Kinematics: kinematics.md
      - Environments: environments.md
      - Training: training.md
      - RL ecosystem: ecosystem.md
  - API reference:
      - rolling_env: api/rolling_env.md
      - rolling_env.geometry: api/geometry.md
      - rolling_env.atlas: api/atlas.md
      - rolling_env.kinematics: api/kinematics.md
      - rolling_env.envs: api/envs.md
      - agents: api/agents.md
  - Project:
      - Results: project/results.md
      - Benchmarks:
          - Overview: project/benchmarks.md
          - Import: project/benchmarks/import.md
          - Geometry: project/benchmarks/geometry.md
          - Whole object (caps): project/benchmarks/caps.md
          - Compact bodies: project/benchmarks/compact.md
          - Branched objects: project/benchmarks/branches.md
          - Blended caps (one surface): project/benchmarks/blended_caps.md
          - Fitted atlas (time, coverage): project/benchmarks/atlas_fit.md
          - Kinematics: project/benchmarks/kinematics.md
          - Step control: project/benchmarks/step_control.md
          - Atlas engine: project/benchmarks/atlas.md
          - Environments: project/benchmarks/env.md
          - Environments before/after: project/benchmarks/env_compare.md
          - Environments 2026-12-14: project/benchmarks/env_2026-12-14.md
          - Environment distances: project/benchmarks/env_distances.md
          - Multi-object envs: project/benchmarks/multi_object.md
          - Cold start: project/benchmarks/cold_start.md
          - Rendering: project/benchmarks/render.md
          - Goal-frame observation: project/benchmarks/goal_frame.md
          - Domain randomisation: project/benchmarks/randomisation.md
          - PPO configs: project/benchmarks/ppo_configs.md
          - PPO configs, speed-tuned: project/benchmarks/ppo_configs_speed_tuned.md
          - Learner wall time: project/benchmarks/learners.md
          - Geodesics: project/benchmarks/geodesic.md
          - Mesh geodesics: project/benchmarks/mesh_geodesic.md
          - Atlas geodesics: project/benchmarks/atlas_geodesic.md
          - v2 envs (atlas engine): project/benchmarks/atlas_env.md
          - v2 envs' accuracy (3-D reference): project/benchmarks/atlas_accuracy.md
          - SB3 callbacks: project/benchmarks/sb3_callbacks.md
          - Random shapes: project/benchmarks/random_shapes.md
          - Sweeps: project/benchmarks/sweep.md
      - Changelog: project/changelog.md
      - Contributing: project/contributing.md
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: sphinx  # the docstrings use reST `:param x:` fields
            show_source: false
            show_root_heading: true
            show_submodules: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
