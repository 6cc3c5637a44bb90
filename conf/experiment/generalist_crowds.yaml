# @package _global_
# The generalist for crowds (docs/notes/crowds.md): experiment=generalist on teams of 3-30 agents (119 teams of six
# shapes), each agent observing its 6 nearest others, episodes as long as the mixture's farthest trip (null: 290 steps),
# a buffer of the same 333 k env transitions at 30 agent slots. Its seed 1 is policies/generalist_crowds (beside the generalist).
defaults:
  - generalist
formation:
  n_agents: 30              # the largest team (the env's agent slots)
env:
  max_steps: null           # the mixture's farthest trip at v_max + 50: 290 steps (line-30)
  observed_neighbours: 6    # in crowds: 6 nearest (with 4: grid-36 70 % against 87 % at 0.38 M frames, one seed)
algo:
  buffer_size: 10000000     # agent rows: 333k env transitions of 30 agent slots
