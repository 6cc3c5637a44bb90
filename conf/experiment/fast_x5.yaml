# @package _global_
# X-5 with the reward variant that learns and the CPU-tuned TD3 (README, "Training").
defaults:
  - override /formation: x
  - override /reward: team  # as measured in the README (the slot term, now the default, is untried on X-5)
formation:
  n_agents: 5
run:
  time_limit_minutes: 30
