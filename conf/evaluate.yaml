# Config of evaluate.py: the training config's schema plus `eval`. With eval.run / eval.checkpoint,
# the run's saved config is rebuilt and only the env.*, formation.* and reward.* overrides of
# this command line are applied on top of it (a new scenario, same policy).
defaults:
  - config
  - _self_

eval:
  run: null               # outputs/<date>/<time> (or a multirun sweep directory: each run in it)
  checkpoint: null        # or one checkpoint file
  use: last               # which checkpoint of a run: last (what it ended with: the product) | best (its best training evaluation)
  policy: rl              # rl (the checkpoint) | classical (formation/evaluation/baselines.py) | random
  episodes: 1000          # seeded episodes, batched in one env
  seed: 2024              # scenario seed: the same seed gives the same episodes and metrics
  name: null              # results in <run>/eval/<name>/ (default: the policy; rl-best for use=best)
  noncooperative: null    # e.g. [8,9]: shortcut for env.noncooperative
  gif: true               # also animate episode 0
  k_f: 0.03               # classical: formation gain
  k_g: 0.1                # classical: goal-distance gain
  k_r: 10.0               # classical: repulsion gain
  r_rep: 1.5              # classical: repulsion radius

hydra:
  output_subdir: .hydra   # Hydra's default (the training config writes its own)
  run:
    dir: outputs/eval/${now:%Y-%m-%d}/${now:%H-%M-%S}
