# Diamond formation (paper Fig. 6): agents evenly spaced on a rhombus outline around the goal; even N >= 4.
# Schema: formation.config.schema.FormationConfig. A_FM = pairwise slot distances, A_GFM = slot distances to the goal.
name: diamond        # built-in shape (formation/task/shapes.py)
n_agents: 10        # number of agents; the shape says which counts it takes
spacing: 2.0       # distance between the two closest slots (>= d_safe; default 2 d_safe)
points: null       # custom shapes only
a_fm: null         # custom shapes only
a_gfm: null        # custom shapes only
shapes: []         # formation=mixed only: the shapes of its teams
min_agents: 3      # formation=mixed only: the smallest team
