# @package _global_
# Diamond-10 with slot shaping, a near-miss ramp, nearest-neighbour observations and the CPU-tuned
# TD3 (README, "X-5 and diamond-10").
defaults:
  - override /formation: diamond
  - override /reward: slots   # team reward alone did not learn at N = 10 (README)
formation:
  n_agents: 10
env:
  num_envs: 24              # 24 x 10 = 240 agent transitions per step, near V-3's 64 x 3: more reuse per update
  max_steps: 150            # the diamond is 10 units across: more time to fly into place
  observed_neighbours: 4    # the 4 nearest agents again, nearest first: collisions are a nearest-neighbour matter
run:
  total_frames: 100000000   # the time limit ends the run
  time_limit_minutes: 60
