# The paper's reward with one team bonus that ends the episode (docs/notes/reward.md). Schema: RewardConfig.
# Same eq. 6-7 (reward/paper.yaml); eq. 5 loses its per-agent ring bonus; one team bonus ends the episode.
defaults:
  - paper
  - _self_

name: team                # a label for logs and tables (the keys below define the reward)
r_goal: 10.0              # paid to every agent on the step rings AND formation edges hold
c_f: -1.0                 # formation shaping, 10x the paper's: the paper's -0.1 barely matters
c_g: -1.0                 # goal-distance shaping, 10x the paper's
goal_bonus: team          # no reward for sitting on one's own ring
termination: ring_and_formation   # the episode ends when the team condition holds
