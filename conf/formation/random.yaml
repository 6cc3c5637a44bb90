# Random slots (formation/task/shapes.py: n of the cells of a grid a third larger, jittered; the same for every N), >= spacing apart; N >= 2.
# Schema: formation.config.schema.FormationConfig. A_FM = pairwise slot distances, A_GFM = slot distances to the goal.
# Starts from v.yaml, which sets every key with its comment: only what differs is here.
defaults:
  - v
  - _self_

name: random      # built-in shape (formation/task/shapes.py)
n_agents: 20       # number of agents; the shape says which counts it takes
