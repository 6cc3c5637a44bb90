# @package _global_
# Diamond-10: the reward that holds with a near-miss ramp, each agent told its own slot, slots assigned
# nearest first in a fixed orientation, nearest-neighbour observations and the CPU-tuned TD3 (README,
# "X-5 and diamond-10": with the index-ordered observation 1 seed of 5 ended above 0 %; "The deployed
# actor": with this preset before its slot bonus, 5 stacked seeds ended at 92.1-95.0 % after 60 minutes;
# with the bonus and the stronger ramp, 10 seeds on an AMD EPYC end at 96.9-99.0 %; with policy checkpoints, every
# last quarter of 10 seeds held, 9 end at 94.8-98.2 %, one never learned: 66.3 %; in each agent's own axes as
# well, all 10 learned by 0.39 M frames, held, and end at 94.5-97.9 %: "Own axes and policy checkpoints").
# The README's samples before that ran in world axes: add env.agent_frame=world to rerun them.
defaults:
  - override /formation: diamond
  - override /reward: hold
formation:
  n_agents: 10
env:
  num_envs: 24              # 24 x 10 = 240 agent transitions per step, near V-3's 64 x 3: more reuse per update
  max_steps: 150            # the diamond is 10 units across: more time to fly into place
  observed_neighbours: 4    # the 4 nearest agents, nearest first: collisions are a nearest-neighbour matter
  observation: slot         # [goal, own slot, 4 nearest] - p_i: no agent has to work out its slot from ten positions
  slot_assignment: greedy   # slots given to agents from their starts, nearest pairs first: fewer crossing paths
  agent_frame: slot         # each agent observes and commands in axes from the goal to its slot: in world axes 1 seed in 10 never learned
reward:
  c_near: -25.0             # per pair, ramping from 0 at d_near = 1.5 to -25 at d_safe: the bonus makes paths bolder, this keeps them apart
  slot_bonus: 1.0           # per agent, per step within d_wp / 2 of its own slot: no agent rests beside its slot (README, "On an AMD EPYC")
  slot_frame: world         # slots at goal + offset: with fitted slots the observed slot turns with the team, and it learned to rotate
run:
  total_frames: 0           # no frame budget: the time limit ends the run
  time_limit_minutes: 60
  select_episodes: 100      # deploy the policy a paired test keeps (formation.selection): the learner dips about once per M frames, the kept policy did not in 20 seeds (README, "Policy checkpoints")
