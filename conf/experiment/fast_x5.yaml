# @package _global_
# X-5 with the reward variant that learns and the CPU-tuned TD3 (README, "Training").
defaults:
  - override /formation: x
formation:
  n_agents: 5
run:
  time_limit_minutes: 30
