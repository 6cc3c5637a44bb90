# The formation task (formation/envs/native.py) as train.py runs it by default: the paper's task (env/paper.yaml, the
# schema's defaults, every key commented there) with the recipe that learns any built-in team (docs/training.md): the
# keys below. Schema: formation.config.schema.EnvConfig.
defaults:
  - paper
  - _self_

num_envs: 48              # batched sub-environments E stepped together: the env step costs about the same at 24 and 48 (docs/notes/training-speed.md)
max_steps: null           # time limit; reaching it sets `truncated` (never `terminated`); null: from the team, the farthest trip at v_max + 50, at least 150
observation: slot         # slot: [goal, own slot, k nearest others] - p_i, nothing depends on N (any team) | paper: absolute positions + one-hot
observed_neighbours: 4    # beyond the paper: the k nearest other agents, nearest first (fewer: marked absent)
slot_assignment: swap     # beyond the paper: fixed (agent i flies slot i) | greedy (slots from the starts, nearest pairs first) | swap (greedy, then pair swaps that uncross paths)
goal_clip: 4.0            # slot observation only: the observed goal shortened to at most this norm, direction kept (0: no limit): a slot 16 from the goal looks like a trained one
neighbour_radius: 1.8     # slot observation only: others farther than this are observed as absent (0: no limit): on its slot (slots >= 2 apart) an agent sees no one
agent_frame: slot         # world | slot: each agent observes and acts in its own axes, x from the goal to its slot (slot observation, world slots)
reassign_on_failure: true  # beyond the paper: when an agent stops, slots are assigned again (needs slot_assignment greedy or swap)
