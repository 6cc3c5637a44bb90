# @package _global_
# X-5 with the reward that holds, a near-miss ramp, its 2 nearest agents observed and the CPU-tuned
# TD3 (README, "The deployed actor": 5 stacked seeds end at 97.0-98.9 % on 1,000 episodes; on an AMD EPYC
# the learner of 1 seed in 5 fell to 0.75 of its best in its last quarter; with policy checkpoints and the whole
# 30 minutes, 10 seeds held every last quarter and end at 97.4-98.6 %: "Policy checkpoints", "On X-5").
# The README's samples before that stopped at 2 M frames without the paired test: add
# run.total_frames=2000000 run.select_episodes=0 to rerun them.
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
  total_frames: 0           # no frame budget: the time limit ends the run: 2 M frames took 22.6 minutes here, and a late seed learned at 1.8 M
  time_limit_minutes: 30
  select_episodes: 100      # deploy the policy a paired test keeps (formation.selection): the learner dipped 6 times in 10 seeds, the kept policy never
