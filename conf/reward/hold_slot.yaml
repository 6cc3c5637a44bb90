# Hold, with each agent paid for holding its own slot (README, "Where the team comes to rest"). Schema: RewardConfig.
# A deterministic policy on relative observations brings the team to one rest point, the same in every
# episode. With hold and the ramp but no bonus it wandered by up to 0.6 (the apex of the V), and when
# it crossed d_wp every episode failed at once: the knife edge. The per-agent bonus keeps each agent's
# rest point inside d_wp / 2 of its slot; one fixed orientation leaves one way to come to
# rest (with fitted slots a second, squeezed one appeared; on V-3 the orientation alone held, in an
# ablation of five seeds); the near-miss ramp takes the contacts.
defaults:
  - hold
  - _self_
name: hold_slot
slot_bonus: 0.5           # per agent, per step it is within d_wp / 2 of its own slot
slot_frame: world         # slots at goal + offset: one orientation, one rest point
c_near: -10.0             # per pair, ramping from 0 at d_near to c_near at d_safe: a warning before the collision cliff
d_near: 1.5
