# Hold the formation to the time limit instead of touching it (docs/notes/knife-edge.md). Schema: RewardConfig.
# team_slot ends the episode on the first step inside d_wp, so the fastest return aims at the edge of
# the tolerance (the knife edge). Here the episode runs to the time limit and every step the team
# holds pays the bonus: inside, the slot term keeps pulling to the centre. r_goal = 1, not 10: a bonus
# paid every step makes each step saved worth r_goal, and at 10 arriving 5 steps sooner paid for a collision.
defaults:
  - team_slot
  - _self_
name: hold
r_goal: 1.0               # per agent, per step the rings AND formation edges hold
termination: never        # the episode ends at env.max_steps (truncated): success = formation held at the end
