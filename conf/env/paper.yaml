# The paper's task (section 4.1): absolute positions observed, agent i flies slot i, world axes, 100 steps; the other
# keys as the default (env/default.yaml, every key commented there). Schema: formation.config.schema.EnvConfig; the
# same values in Python: formation.config.paper.paper_env().
defaults:
  - default
  - _self_

num_envs: 64              # batched sub-environments E stepped together
max_steps: 100            # time limit; reaching it sets `truncated` (never `terminated`)
observation: paper        # absolute positions [p_i, p_g, p_j (j != i)] + one-hot of i (section 4.1.1)
observed_neighbours: 0    # none: every agent's position is in the observation already
slot_assignment: fixed    # agent i flies slot i (the paper's A_FM / A_GFM rows)
goal_clip: 0.0            # slot observation only (0: no limit)
neighbour_radius: 0.0     # slot observation only (0: no limit)
agent_frame: world        # every agent observes and acts in the world's axes
reassign_on_failure: false  # a failed agent's slot stays empty
