# The default reward (docs/rewards.md), the schema's defaults (formation.config.schema.RewardConfig), every key
# commented here: the paper's eq. 4-7 (reward=paper) with a team bonus paid every step the formation holds, each
# agent's distance to its own slot, a bonus for holding it and a near-miss ramp. How each term came in: docs/notes/reward.md, docs/notes/knife-edge.md
# (the steps before it: reward=team -> team_slot -> hold -> hold_slot).
# A deterministic policy brings the team to one rest point, the same in every episode. With hold and the ramp but
# no bonus it wandered by up to 0.6 (the apex of the V), and when it crossed d_wp every episode failed at once: the
# knife edge. The per-agent bonus keeps each agent's rest point inside d_wp / 2 of its slot; one fixed orientation
# leaves one way to come to rest (with fitted slots a second, squeezed one appeared); the near-miss ramp takes the
# contacts. Bonus 1 and ramp -25: the values of the diamond-10 specialist and of the generalist, which learn every team.
name: hold_slot           # a label for logs and tables (the keys below define the reward)
r_goal: 1.0               # per agent, per step the rings AND formation edges hold (10 with a bonus paid every step made a step saved worth a collision)
r_collision: -50.0        # per pair closer than env.d_safe (paper)
c_f: -1.0                 # formation shaping, 10x the paper's: the paper's -0.1 barely matters
c_g: -1.0                 # goal-distance shaping, 10x the paper's
goal_bonus: team          # r_goal to every agent on steps where the whole team holds rings + formation (no reward for one's own ring)
termination: never        # the episode runs to env.max_steps (truncated): success = the formation held at the end, not touched once
c_slot: -1.0              # per unit of distance to one's own slot, per step (not divided by N): no translated equilibrium
slot_bonus: 1.0           # per agent, per step it is within d_wp / 2 of its own slot
slot_frame: world         # slots at goal + offset: one orientation, one rest point (fit: rotated about the goal to best fit the agents)
c_near: -25.0             # per pair, ramping from 0 at d_near to c_near at d_safe: a warning before the collision cliff (the bonus makes paths bolder)
d_near: 1.5               # where the near-miss ramp starts (> env.d_safe)
