# @package _global_
# The paper's diamond-formation experiment (Fig. 6): eq. 4-7 with Table 1, Table 1 TD3.
defaults:
  - override /formation: diamond
  - override /reward: paper
  - override /algo: td3
formation:
  n_agents: 10
env:
  max_steps: 150
  observation: paper        # the paper's absolute positions (section 4.1.1)
