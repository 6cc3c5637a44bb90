# The paper's reward with one team bonus that ends the episode (docs/notes/reward.md). Schema: RewardConfig.
# Same eq. 6-7; eq. 5 loses its per-agent ring bonus; one team bonus ends the episode.
name: team                # a label for logs and tables (the keys below define the reward)
r_goal: 10.0              # paid to every agent on the step rings AND formation edges hold
r_collision: -50.0        # per pair closer than d_safe (paper)
d_wp: 0.5                 # tolerance on goal distances and formation edges (paper)
d_safe: 1.0               # collision distance (paper)
c_f: -1.0                 # formation shaping, 10x the paper's: the paper's -0.1 barely matters
c_g: -1.0                 # goal-distance shaping, 10x the paper's
goal_bonus: team          # no reward for sitting on one's own ring
termination: ring_and_formation   # the episode ends when the team condition holds
c_slot: 0.0               # beyond the paper: weight of each agent's distance to its slot, per step (0 = off)
slot_bonus: 0.0           # beyond the paper: paid to an agent every step it is within d_wp / 2 of its own slot (0 = off)
slot_frame: fit           # the slots of c_slot and slot_bonus: fit (rotated about the goal to best fit the agents) | world (goal + offset)
c_near: 0.0               # beyond the paper: per pair, times the near-miss ramp (0 at d_near, 1 at d_safe); 0 = off
d_near: 1.5               # where the near-miss ramp starts (> d_safe)
