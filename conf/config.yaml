# Root config of train.py / evaluate.py. Schema: formation.config.schema.Config (typed: a wrong key or type
# is rejected before any work starts). Every group below has a commented YAML in conf/<group>/.
defaults:
  - base_config
  - formation: v
  - env: default          # env=vmas: the same task under VMAS physics
  - reward: hold_slot     # hold + a per-agent slot bonus, one orientation, the near-miss ramp (docs/rewards.md); hold, team_slot, paper: the steps before
  - algo: td3_fast        # tuned for minutes on a CPU, deploys the Polyak-averaged actor; td3: Table 1's values; mappo, ippo: PPO
  - model: mlp
  - logger: csv
  - _self_
  - experiment: null      # presets: paper_v3, paper_x5, paper_diamond10 (the paper's settings), generalist (after _self_: they win)

seed: 0                   # fixes everything: networks, noise, buffer sampling, episodes
device: cpu               # cpu | cuda | cuda:K | auto
resume: null              # a run directory or checkpoint to continue (its config is reused)

run:
  seeds: 1                # K > 1: K independent runs in one process (5 seeds: 2.3x the wall time of one at the same frames; docs/training.md)
  total_frames: 500000    # the budget: sub-env steps (E parallel envs x env steps) per seed, whatever the team (docs/training.md); 0: none
  steps_per_batch: 5      # batched env steps collected between update phases (5 x 48 envs: 240 frames a batch)
  time_limit_minutes: 60  # a safety net: stop after this much training wall time (summed over resumes; 0 = no limit)
  eval_every_frames: 32000
  eval_episodes: 200      # seeded evaluation episodes, batched in one env
  eval_seed: 12345        # the same scenarios at every evaluation
  keep_checkpoints: 3     # periodic checkpoints kept besides last.pt and best.pt
  checkpoint_every_frames: 320000
  select_episodes: 100    # > 0: deploy the policy kept by a paired test on this many fresh scenarios at each evaluation (TD7's policy checkpoints; 0: the learner's)
  select_tolerance: 0.02  # ... the learner's actor replaces the kept one unless its success rate there is lower by more than this
  stop_success: 0.99      # > 0 (0: train to the budget): the run stops once every seed's deployed policy held this success rate (evaluation and paired test) ...
  stop_evaluations: 3     # ... at this many training evaluations in a row (docs/training.md); the frame budget stays the cap
  save_buffer: true       # dump the replay buffer with last.pt, for exact resumes
  progress: true          # tqdm bar: frames, rate, ETA, latest success
  threads: 0              # torch threads; 0 = torch's default

hydra:
  output_subdir: null     # train.py writes <run>/.hydra/ itself, once the run owns its directory and its config is valid
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}   # each job's overrides are in <subdir>/.hydra/overrides.yaml
  job:
    chdir: false
