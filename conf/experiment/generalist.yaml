# @package _global_
# One policy for any team (README, "One policy for any team"): teams of 3-12 agents in six shapes,
# drawn per episode inside one batched env, seen through the slot observation (goal, own slot and
# the k nearest others within a radius, relative to the agent: nothing depends on N or on agent
# indices), with the diamond-10 specialist's recipe (hold + slot bonus 1 + near-miss ramp -25, world-frame
# slots, 24 sub-envs), each agent in its own axes with the goal clipped to 4. Measured (README, v10, AMD EPYC):
# 3 stacked seeds in 60 minutes, deployed with swap slots: every team it trained on 97.9-99.8 %, circle-50 (held
# out) 99.7 %, Fig. 7 94.4 % (v5, world axes and the goal unclipped: circle-50 0 %). Random roles
# (env.noncooperative_prob / env.failure_prob 0.3) learned less in v3 and v4: off here.
defaults:
  - override /formation: mixed
  - override /reward: hold
env:
  num_envs: 24              # the diamond-10 specialist's: 2.3x the updates per agent transition of 64 (v3); V-7 0 -> 95-97 % on 2 seeds of 3
  observation: slot
  observed_neighbours: 4    # the 4 nearest others, nearest first (fewer: marked absent)
  neighbour_radius: 1.8     # ... and only those closer than 1.8 (slots are >= 2 apart): on its slot an agent sees no one, whatever the team
  slot_assignment: greedy   # slots assigned from the starts, nearest first: fewer crossing paths (v5 trained so; evaluate
                            # with env.slot_assignment=swap: pair swaps uncross the rest, grid-20 27 -> 99.7 %, README)
  reassign_on_failure: true # an agent that stops gives up its slot for the one it stands beside (failures 78 / 60 -> 97 / 94 %)
  max_steps: 150            # a 12-agent circle is 8 units across: time to fly into place
  agent_frame: slot         # each agent observes and acts in its own axes, x from the goal to its slot: every agent of a circle
                            # sees one picture, and circle-50 holds (v10: 99.7 %; v5 in world axes: 0 %)
  goal_clip: 4.0            # the observed goal at most 4 away: a slot 16 from the goal (circle-50) looks like a trained one
reward:
  slot_bonus: 1.0           # per agent, per step within 0.25 of its own slot: each agent paid for holding its place (v5)
  c_near: -25.0             # per pair, ramping from 0 at d_near = 1.5 to -25 at d_safe: the bonus makes paths bolder (v5; v4: -10)
  slot_frame: world         # slots at goal + offset: fitted slots turn with the team, and the diamond learned to rotate
algo:
  batch_size: 512           # agent rows per update, absent ones included (about 40 % of them)
  buffer_size: 4000000      # agent rows: 333k env transitions of 12 agent slots, the same history as V-3's 1M / 3
run:
  total_frames: 0           # no frame budget: the time limit ends the run
  time_limit_minutes: 60
  checkpoint_every_frames: 192000  # each seed's frames_*.pt: what experiments/generalist_scaling.py plays on fixed teams
  keep_checkpoints: 40
