# The paper's reward, eq. 4-7, constants of Table 1, and its end of episode. Schema: RewardConfig.
# Kept for reproduction: taken literally it does not teach the formation (see README).
name: paper
r_goal: 10.0              # r_goal: paid every step an agent is within d_wp of its goal distance
r_collision: -50.0        # r_collision: per pair closer than d_safe
d_wp: 0.5                 # d_wap: waypoint tolerance on the goal distance (and formation edges)
d_safe: 1.0               # d_safe: collision distance
c_f: -0.1                 # C_f: formation-error weight (divided by N)
c_g: -0.1                 # C_g: goal-distance weight (divided by N)
goal_bonus: ring          # ring: eq. 5 as written | team: r_goal once the whole formation holds
termination: ring         # ring: all cooperative agents on their rings | ring_and_formation | never
c_slot: 0.0               # beyond the paper: weight of each agent's distance to its slot, per step (0 = off)
slot_bonus: 0.0           # beyond the paper: paid to an agent every step it is within d_wp / 2 of its own slot (0 = off)
slot_frame: fit           # the slots of c_slot and slot_bonus: fit (rotated about the goal to best fit the agents) | world (goal + offset)
c_near: 0.0               # beyond the paper: per pair, times the near-miss ramp (0 at d_near, 1 at d_safe); 0 = off
d_near: 1.5               # where the near-miss ramp starts (> d_safe)
