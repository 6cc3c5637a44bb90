# @package _global_
# The paper's V-formation experiment exactly: eq. 4-7 with Table 1, its end of episode, Table 1 TD3.
defaults:
  - override /formation: v
  - override /reward: paper
  - override /algo: td3
  - override /env: paper
formation:
  n_agents: 3
run:
  total_frames: 2000000     # the budget these presets ran with before the defaults learned any team
  time_limit_minutes: 10
  select_episodes: 0        # the learner's actor, as the paper deploys it
