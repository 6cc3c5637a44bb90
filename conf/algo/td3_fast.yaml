# Multi-agent TD3 tuned to learn in minutes on a 2-core CPU: the default (docs/algorithms.md), the schema's defaults
# (formation.config.schema.TD3Config), every key commented here. Values other than the paper's Table 1 (algo=td3)
# are marked with *.
defaults:
  - /schema/algo_td3@_here_
  - _self_

name: td3
gamma: 0.99                    # gamma (Table 1)
lr_actor: 3.0e-4               # * lr_theta (Table 1: 1e-4): faster actor (measured: lower formation error than 1e-4 at equal frames)
lr_critic: 1.0e-3              # lr_phi (Table 1)
polyak: 0.995                  # rho (Table 1): target <- rho target + (1 - rho) online
buffer_size: 1000000           # D (Table 1), counted in agent transitions
batch_size: 256                # * B (Table 1: 1000), counted in agent transitions: updates stay cheap on a CPU
exploration_noise: 0.2         # * epsilon (Table 1: 0.1): exploration std, as a fraction of v_max; more exploration early ...
exploration_noise_end: 0.05    # * ... annealed down for precise formations (the paper: no annealing)
exploration_anneal_frames: 600000  # * frames over which the noise falls to exploration_noise_end (0: constant)
policy_noise: 0.2              # target smoothing std x v_max (TD3's default; the paper gives none)
noise_clip: 0.5                # c (Table 1): smoothing noise clip, as a fraction of v_max
policy_delay: 2                # TD3's delayed actor update (Algorithm 1, "if time to update policy")
deploy: target                 # * the actor evaluated, saved and exported: target (the loss's Polyak average: its evaluations do not dip with single updates) | online (Algorithm 1)
updates_per_step: 4.0          # * gradient steps per batched env step (Algorithm 1: one): four per step of 48 envs, one per 12 frames
warmup_frames: 6400            # * uniform random actions first ("if memory can provide minibatch"): 100 batched steps of 64 envs
reward_scale: 0.1              # * rewards times this in the critic's targets: keeps Q targets O(1-10) with r_goal = 10 and r_collision = -50
compile: null                  # torch.compile the update, in CUDA graphs on cuda; null: on cuda only (eager was faster on a 2-core CPU: docs/notes/training-speed.md)
matmul_precision: null         # the update's float32 matmuls (torch.set_float32_matmul_precision): highest (float32) | high | medium (bfloat16
                               # products, float32 sums, on a CPU with oneDNN; TF32 on cuda); null: medium from 600 agent rows an update, all seeds
                               # (the grid's 3 seeds: 1.5x the updates/s; the generalist: 1.56x its run), highest below (one seed: no gain). Collection
                               # and evaluation stay float32 (docs/notes/training-speed.md)
