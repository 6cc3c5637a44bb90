# The paper's task (section 4.1): absolute positions observed, agent i flies slot i, world axes, 100 steps.
# Schema: formation.config.EnvConfig. Every key of env/default.yaml that the defaults changed, set back.
defaults:
  - default
  - _self_
num_envs: 64              # batched sub-environments (not the paper's: its text trains one episode at a time)
max_steps: 100            # time limit; reaching it sets `truncated`
observation: paper        # the paper's absolute positions (section 4.1.1)
observed_neighbours: 0    # no neighbour block
slot_assignment: fixed    # agent i flies slot i (the paper's A_FM / A_GFM rows)
goal_clip: 0.0            # slot observation only
neighbour_radius: 0.0     # slot observation only
agent_frame: world        # world velocities (the paper's action)
reassign_on_failure: false
