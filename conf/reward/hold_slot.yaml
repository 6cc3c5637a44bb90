# Hold, with each agent paid for holding its own slot (docs/rewards.md; docs/notes/knife-edge.md). Schema: RewardConfig.
# A deterministic policy on relative observations brings the team to one rest point, the same in every
# episode. With hold and the ramp but no bonus it wandered by up to 0.6 (the apex of the V), and when
# it crossed d_wp every episode failed at once: the knife edge. The per-agent bonus keeps each agent's
# rest point inside d_wp / 2 of its slot; one fixed orientation leaves one way to come to rest (with
# fitted slots a second, squeezed one appeared); the near-miss ramp takes the contacts. Bonus 1 and
# ramp -25: the values of the diamond-10 specialist and of the generalist, which learn every team.
defaults:
  - hold
  - _self_
name: hold_slot
slot_bonus: 1.0           # per agent, per step it is within d_wp / 2 of its own slot
slot_frame: world         # slots at goal + offset: one orientation, one rest point
c_near: -25.0             # per pair, ramping from 0 at d_near to c_near at d_safe: a warning before the collision cliff (the bonus makes paths bolder)
d_near: 1.5
