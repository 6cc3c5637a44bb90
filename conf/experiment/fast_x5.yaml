# @package _global_
# X-5 with the reward that holds, its 2 nearest agents observed and the CPU-tuned TD3 (README,
# "X-5 and diamond-10": 5 stacked seeds end at 85.5-91.9 %, every ring reached, the rest collisions).
defaults:
  - override /formation: x
  - override /reward: hold
formation:
  n_agents: 5
env:
  observed_neighbours: 2    # the 2 nearest agents again, nearest first
run:
  time_limit_minutes: 30
