# @package _global_
# The paper's X-formation experiment (Fig. 5): eq. 4-7 with Table 1, Table 1 TD3.
defaults:
  - override /formation: x
  - override /reward: paper
  - override /algo: td3
  - override /env: paper
formation:
  n_agents: 5
run:
  total_frames: 2000000     # the budget these presets ran with before the defaults learned any team
  time_limit_minutes: 10
  select_episodes: 0        # the learner's actor, as the paper deploys it
