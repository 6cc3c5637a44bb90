# @package _global_
# One policy for any team (README, "One policy for any team"): teams of 3-12 agents in six shapes,
# drawn per episode inside one batched env, seen through the slot observation (goal, own slot and
# the k nearest others relative to the agent: nothing depends on N or on agent indices).
# Measured (README): with these settings and a 1M-row buffer, 85-91 % on the mixture after 0.5-1 M
# frames, then a collapse; the 4M-row buffer below is the suspected fix, not yet measured. Random
# roles (env.noncooperative_prob / env.failure_prob), reward=hold and env.observe_goal=false
# together learned far less (58 % best): off here.
defaults:
  - override /formation: mixed
  - override /reward: team_slot
env:
  observation: slot
  observed_neighbours: 4    # the 4 nearest others, nearest first (fewer: marked absent)
  slot_assignment: greedy   # slots assigned from the starts, nearest first: fewer crossing paths
  max_steps: 150            # a 12-agent circle is 8 units across: time to fly into place
algo:
  batch_size: 512           # agent rows per update, absent ones included (about 40 % of them)
  buffer_size: 4000000      # agent rows: 333k env transitions of 12 agent slots, the same history as V-3's 1M / 3
run:
  total_frames: 100000000   # the time limit ends the run
  time_limit_minutes: 60
