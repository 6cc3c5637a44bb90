# A mixture of teams (formation/task/teams.py): every episode draws a shape of `shapes` uniformly, then a
# size in min_agents..n_agents that the shape accepts uniformly. Needs
# env.observation=slot (an observation that does not depend on N). Schema: formation.config.schema.FormationConfig.
# Starts from v.yaml, which sets every key with its comment: only what differs is here.
defaults:
  - v
  - _self_

name: mixed
n_agents: 12       # the largest team = the env's agent slots; a smaller team leaves the rest absent (padding)
spacing: 2.0       # distance between the two closest slots of every shape
min_agents: 3      # the smallest team
shapes: [v, x, diamond, line, circle, grid]
