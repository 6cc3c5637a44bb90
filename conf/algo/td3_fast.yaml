# TD3 tuned to learn in minutes on a 2-core CPU: the default (docs/algorithms.md). Schema: formation.config.schema.TD3Config.
# Differences from Table 1 (algo/td3.yaml) are marked with *.
defaults:
  - td3
  - _self_
batch_size: 256                # * agent transitions per step: updates stay cheap on a CPU
updates_per_step: 4.0          # * four gradient steps per batched step of 48 envs: one per 12 frames, as two per step of 24
reward_scale: 0.1              # * keeps Q targets O(1-10) with r_goal = 10 and r_collision = -50
exploration_noise: 0.2         # * more exploration early ...
exploration_noise_end: 0.05    # * ... annealed down for precise formations
exploration_anneal_frames: 600000
warmup_frames: 6400            # 100 batched steps of 64 envs
lr_actor: 3.0e-4               # * faster actor (measured: lower formation error than 1e-4 at equal frames)
deploy: target                 # * evaluate, save and export the Polyak-averaged actor: its evaluations do not dip with single updates
