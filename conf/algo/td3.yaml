# Multi-agent TD3 with the paper's Table 1 values. Schema: formation.config.schema.TD3Config.
defaults:
  - /schema/algo_td3@_here_
  - _self_

name: td3
gamma: 0.99                    # gamma (Table 1)
lr_actor: 1.0e-4               # lr_theta (Table 1)
lr_critic: 1.0e-3              # lr_phi (Table 1)
polyak: 0.995                  # rho (Table 1): target <- rho target + (1 - rho) online
buffer_size: 1000000           # D (Table 1), counted in agent transitions
batch_size: 1000               # B (Table 1), counted in agent transitions (ceil(B / N) env steps)
exploration_noise: 0.1         # epsilon (Table 1): exploration std, as a fraction of v_max
exploration_noise_end: 0.1     # annealing target (no annealing in the paper)
exploration_anneal_frames: 0
policy_noise: 0.2              # target smoothing std x v_max (TD3's default; the paper gives none)
noise_clip: 0.5                # c (Table 1): smoothing noise clip, as a fraction of v_max
policy_delay: 2                # TD3's delayed actor update (Algorithm 1, "if time to update policy")
deploy: online                 # the actor evaluated, saved and exported: online (Algorithm 1) | target (the loss's Polyak average)
updates_per_step: 1.0          # gradient steps per batched env step (Algorithm 1: one)
warmup_frames: 5000            # uniform random actions first ("if memory can provide minibatch")
reward_scale: 1.0              # rewards as they are
compile: null                  # torch.compile the update, in CUDA graphs on cuda; null: on cuda only (eager was faster on a 2-core CPU: docs/notes/training-speed.md)
