# The paper's reward, eq. 4-7, constants of Table 1, and its end of episode: the default reward (reward/hold_slot.yaml,
# every key commented there) with the keys below. Schema: RewardConfig; in Python: formation.config.paper.paper_reward().
# Kept for reproduction: taken literally it does not teach the formation (see README).
defaults:
  - hold_slot
  - _self_

name: paper
r_goal: 10.0              # r_goal: paid every step an agent is within d_wp of its goal distance (d_wap and d_safe: env.d_wp, env.d_safe; r_collision as the default)
c_f: -0.1                 # C_f: formation-error weight (divided by N)
c_g: -0.1                 # C_g: goal-distance weight (divided by N)
goal_bonus: ring          # ring: eq. 5 as written | team: r_goal once the whole formation holds
termination: ring         # ring: all cooperative agents on their rings | ring_and_formation | never
c_slot: 0.0               # beyond the paper: off
slot_bonus: 0.0           # beyond the paper: off
slot_frame: fit           # the slots of c_slot and slot_bonus (unused here): fit (rotated about the goal to best fit the agents) | world
c_near: 0.0               # beyond the paper: off
