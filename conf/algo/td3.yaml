# Multi-agent TD3 with the paper's Table 1 values: the default (algo/td3_fast.yaml, every key commented there) with
# the keys below. Schema: formation.config.schema.TD3Config; the same values: formation.config.paper.PAPER["algo"].
defaults:
  - td3_fast
  - _self_

lr_actor: 1.0e-4               # lr_theta (Table 1)
batch_size: 1000               # B (Table 1), counted in agent transitions (ceil(B / N) env steps)
exploration_noise: 0.1         # epsilon (Table 1): exploration std, as a fraction of v_max
exploration_noise_end: 0.1     # no annealing (the paper has none)
exploration_anneal_frames: 0
deploy: online                 # the actor the gradient steps move (Algorithm 1)
updates_per_step: 1.0          # gradient steps per batched env step (Algorithm 1: one)
warmup_frames: 5000            # uniform random actions first ("if memory can provide minibatch")
reward_scale: 1.0              # rewards as they are
matmul_precision: highest      # float32 matmuls in the update (null would take bfloat16 products at these 1,002 agent rows)
