# @package _global_
# The paper's X-formation experiment (Fig. 5): eq. 4-7 with Table 1, Table 1 TD3.
defaults:
  - override /formation: x
  - override /reward: paper
  - override /algo: td3
formation:
  n_agents: 5
env:
  observation: paper        # the paper's absolute positions (section 4.1.1)
