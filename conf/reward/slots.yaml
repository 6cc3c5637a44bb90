# The team variant plus slot shaping and a near-miss ramp (docs/notes/x5-and-diamond10.md). Schema: RewardConfig.
# Eq. 6's pairwise sum makes each agent's reward depend on N - 1 others: at N = 10 the shared
# critic never found the formation. Here each agent also pays its own distance to its slot,
# and a near-miss ramp before the collision cliff.
defaults:
  - team
  - _self_
name: slots
c_slot: -1.0              # per unit of distance to one's slot, per step (not divided by N)
slot_frame: fit           # fit: slots rotated about the goal to best fit the agents (orientation free) | world
c_near: -10.0             # per pair, ramping from 0 at d_near to c_near at d_safe (added to r_C): a warning before eq. 7's cliff
d_near: 1.5
