# @package _global_
# The paper's V-formation experiment exactly: eq. 4-7 with Table 1, its end of episode, Table 1 TD3.
defaults:
  - override /formation: v
  - override /reward: paper
  - override /algo: td3
formation:
  n_agents: 3
env:
  observation: paper        # the paper's absolute positions (section 4.1.1)
