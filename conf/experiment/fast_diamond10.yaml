# @package _global_
# Diamond-10 with slot shaping and the CPU-tuned TD3 (README, "X-5 and diamond-10").
defaults:
  - override /formation: diamond
  - override /reward: slots   # team reward alone did not learn at N = 10 (README)
formation:
  n_agents: 10
env:
  max_steps: 150            # the diamond is 10 units across: more time to fly into place
  observed_neighbours: 4    # the 4 nearest agents again, nearest first: collisions are a nearest-neighbour matter
run:
  total_frames: 100000000   # the time limit ends the run
  time_limit_minutes: 60
