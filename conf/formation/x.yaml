# X formation (paper Fig. 5): agent 0 on the goal, four diagonal arms; N = 4k + 1.
# Schema: formation.config.schema.FormationConfig. A_FM = pairwise slot distances, A_GFM = slot distances to the goal.
# Starts from v.yaml, which sets every key with its comment: only what differs is here.
defaults:
  - v
  - _self_

name: x        # built-in shape (formation/task/shapes.py)
n_agents: 5        # number of agents; the shape says which counts it takes
