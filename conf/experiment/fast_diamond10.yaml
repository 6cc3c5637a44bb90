# @package _global_
# Diamond-10 with the reward variant that learns and the CPU-tuned TD3 (README, "Training").
defaults:
  - override /formation: diamond
formation:
  n_agents: 10
env:
  max_steps: 150            # the diamond is 10 units across: more time to fly into place
run:
  time_limit_minutes: 60
