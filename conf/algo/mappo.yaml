# MAPPO: PPO with a shared policy and a centralized value (formation/algorithms/ppo.py), as TorchRL's
# sota-implementations/multiagent/mappo_ippo.py composes it. Schema: formation.config.schema.PPOConfig.
defaults:
  - /schema/algo_mappo@_here_
  - _self_

name: mappo
critic: centralized        # every agent's observation in, one value per agent (per-agent networks)
gamma: 0.99
gae_lambda: 0.95           # GAE's lambda
lr: 3.0e-4                 # Adam, policy and value together
rollout_steps: 50          # batched env steps per batch: E x 50 frames (replaces run.steps_per_batch)
epochs: 10                 # passes over each batch
minibatch_size: 4096       # agent transitions per gradient step (ceil(4096 / N) env steps)
clip_epsilon: 0.2          # PPO's ratio clip
entropy_coeff: 0.0         # > 0: an entropy bonus (estimated by sampling: TanhNormal has no closed form)
critic_coeff: 1.0          # weight of the value loss (smooth L1)
normalize_advantage: true  # per minibatch
max_grad_norm: 1.0         # gradient clipping (null: none)
reward_scale: 0.1          # rewards times this in the returns: values O(1-10) with r_collision = -50
init_log_std: -0.5         # the policy's pre-tanh log std at the start (state independent, learned)
