# A formation of your own: either slot points relative to the goal, or explicit matrices.
# Schema: formation.config.schema.FormationConfig. Slots closer than env.d_safe are rejected.
name: custom
n_agents: null     # taken from the points / matrices (set it to have it checked)
spacing: 2.0       # unused for custom shapes
points:            # slot offsets [x, y] from the goal; A_FM and A_GFM are derived from them
  - [0.0, 0.0]
  - [-2.0, 2.0]
  - [-2.0, -2.0]
  - [-4.0, 0.0]
a_fm: null         # alternatively: explicit N x N desired distances (symmetric, zero diagonal) ...
a_gfm: null        # ... and N desired distances to the goal (set points: null then)
shapes: []         # formation=mixed only: the shapes of its teams
min_agents: 3      # formation=mixed only: the smallest team
