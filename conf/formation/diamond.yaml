# Diamond formation (paper Fig. 6): agents evenly spaced on a rhombus outline around the goal; even N >= 4.
# Schema: formation.config.schema.FormationConfig. A_FM = pairwise slot distances, A_GFM = slot distances to the goal.
# Starts from v.yaml, which sets every key with its comment: only what differs is here.
defaults:
  - v
  - _self_

name: diamond        # built-in shape (formation/task/shapes.py)
n_agents: 10        # number of agents; the shape says which counts it takes
