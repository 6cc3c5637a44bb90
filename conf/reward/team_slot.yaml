# The team variant plus each agent's distance to its slot (docs/notes/reward.md). Schema: RewardConfig.
# Eq. 6's pairwise term lets a whole formation
# stand translated off the goal (moving alone, an agent gains on its ring what it loses on its
# edges); the slot term pulls every agent to its own place, so that equilibrium is gone.
defaults:
  - team
  - _self_
name: team_slot
c_slot: -1.0              # per unit of distance to one's slot, per step (not divided by N)
slot_frame: fit           # fit: slots rotated about the goal to best fit the agents (orientation free) | world
