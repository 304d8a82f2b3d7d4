# The quad_mj documentation site: `mkdocs build --strict` (CI) or `mkdocs serve` from the repository
# root. The pages are docs/*.md; the API reference is generated from the docstrings by mkdocstrings
# (it reads the package's source, so `pip install -e .` is not needed to build, only to run).
site_name: quad_mj
site_description: >-
  The physics-aware quadcopter of Shen & Chan on MuJoCo: Action2RPM, motor lag and gyroscopic torque
  inside mj_step; dm_control, gymnasium and batched TorchRL environments; DDPG, TD3, SAC and PPO with
  TorchRL; Rerun recordings.
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - toc.follow
    - search.suggest
    - content.code.copy
  palette:
    - scheme: default
      primary: indigo
      toggle: {icon: material/brightness-7, name: dark mode}
    - scheme: slate
      primary: indigo
      toggle: {icon: material/brightness-4, name: light mode}

# The scripts beside the pages (docs/frame_figure.py draws img/frame.png, docs/hooks.py is below)
# are not part of the site.
exclude_docs: |
  *.py
  __pycache__/

hooks:
  - docs/hooks.py    # Sphinx roles in docstrings (:class:`X`) shown as code, not as ":class:X"

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Environments and tasks:
      - Environments: environments.md
      - Tasks: tasks.md
      - "Hover (Stage 1)": tasks/hover.md
      - "Pitch (Stage 2)": tasks/pitch.md
      - "Goal3D (Stage 3)": tasks/goal3d.md
      - Your own task and reward: tasks/custom.md
  - Physics: physics.md
  - Training: training.md
  - Scaling out: scaling.md
  - Replay and visualization: replay.md
  - Sim-to-real:
      - Sim-to-real: sim2real.md
      - The Crazyflie airframe: crazyflie.md
      - Deploying to a Crazyflie: deploy-crazyflie.md
  - Results:
      - Results: results.md
      - The baseline controller: baseline.md
      - Results log: results-log.md
  - Architecture: architecture.md
  - API reference:
      - api/index.md
      - quad_mj: api/package.md
      - quad_mj.sim: api/sim.md
      - quad_mj.tasks: api/tasks.md
      - quad_mj.envs: api/envs.md
      - quad_mj.eval: api/eval.md
      - quad_mj.rl: api/rl.md
      - quad_mj.deploy: api/deploy.md
      - quad_mj.viz: api/viz.md
  - Changelog: changelog.md

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: false
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            heading_level: 2

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite
  - pymdownx.superfences:
      custom_fences:
        - name: mermaid
          class: mermaid
          format: !!python/name:pymdownx.superfences.fence_code_format
  - pymdownx.snippets:
      base_path: [!relative $config_dir]   # docs/changelog.md includes the repository's CHANGELOG.md
      check_paths: true
