site_name: formation
site_description: Decentralized multi-agent formation control with deep reinforcement learning, built from TorchRL parts.
repo_name: formation
docs_dir: docs
exclude_docs: |
  _hooks/
hooks:
  - docs/_hooks/generated_pages.py
extra_css: [stylesheets/extra.css]
theme:
  name: material
  font: false   # the system's fonts: the site fetches nothing from the internet
  features: [navigation.sections, navigation.top, content.code.copy]
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            show_source: true
            docstring_style: google
            show_root_heading: true
            members_order: source
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
validation:
  nav:
    omitted_files: info
  links:
    not_found: warn
    anchors: info
    unrecognized_links: info
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The task:
      - The task and the environment: task.md
      - Under VMAS physics: vmas.md
      - Formations: formations.md
      - Rewards: rewards.md
  - Training:
      - Algorithms: algorithms.md
      - Seeds, sweeps, resumes, checkpoints: training.md
      - One policy for any team: generalist.md
      - "The shipped generalist's card": policies/generalist.md
      - "The crowds policy's card": policies/generalist_crowds.md
  - Evaluation:
      - Evaluation, metrics, baseline: evaluation.md
      - Onboard export: export.md
  - Results: results.md
  - Benchmarks: benchmarks.md
  - Reproducibility: reproducibility.md
  - Notes:
      - notes/index.md
      - The reward: notes/reward.md
      - The knife edge: notes/knife-edge.md
      - X-5 and diamond-10: notes/x5-and-diamond10.md
      - Dips and policy checkpoints: notes/dips-and-policy-checkpoints.md
      - Own axes (AMD EPYC): notes/amd-epyc-and-own-axes.md
      - MAPPO vs TD3: notes/mappo-vs-td3.md
      - BenchMARL side by side: notes/benchmarl.md
      - Defaults for any team: notes/any-team-defaults.md
      - Training at the machine's speed: notes/training-speed.md
      - The time limit from the team: notes/time-limit.md
      - A thousand agents: notes/thousand-agents.md
      - Obstacles: notes/obstacles.md
      - Crowds: notes/crowds.md
      - "The generalist's recipe": notes/generalist-recipe.md
      - Removed switches: notes/removed-switches.md
      - Rerunning an older command: notes/rerunning-older-commands.md
  - Reference:
      - Catalogue: reference/catalogue.md
      - Configuration: reference/config.md
      - Code layout: reference/layout.md
      - API:
          - reference/api/index.md
          - Configuration: reference/api/config.md
          - The task: reference/api/task.md
          - Environments: reference/api/envs.md
          - Algorithms and networks: reference/api/algorithms.md
          - Run files: reference/api/runs.md
          - Deployment: reference/api/deploy.md
          - Evaluation: reference/api/evaluation.md
          - Training: reference/api/training.md
  - Changelog: changelog.md
