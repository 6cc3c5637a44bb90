# Square-ish grid centred on the goal, filled row by row; N >= 2.
# Schema: formation.config.schema.FormationConfig. A_FM = pairwise slot distances, A_GFM = slot distances to the goal.
# Starts from v.yaml, which sets every key with its comment: only what differs is here.
defaults:
  - v
  - _self_

name: grid        # built-in shape (formation/task/shapes.py)
n_agents: 4        # number of agents; the shape says which counts it takes
