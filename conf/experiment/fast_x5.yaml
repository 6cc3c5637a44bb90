# @package _global_
# X-5 with the reward that holds, a near-miss ramp, its 2 nearest agents observed and the CPU-tuned
# TD3 (README, "The deployed actor": 5 stacked seeds end at 97.0-98.9 % on 1,000 episodes).
defaults:
  - override /formation: x
  - override /reward: hold
formation:
  n_agents: 5
env:
  observed_neighbours: 2    # the 2 nearest agents again, nearest first
reward:
  c_near: -10.0             # per pair, ramping from 0 at d_near = 1.5 to -10 at d_safe: contacts 0.2 -> 0.02 per episode
run:
  time_limit_minutes: 30
