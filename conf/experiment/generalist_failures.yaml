# @package _global_
# The generalist trained with failing agents (docs/notes/crowds.md): experiment=generalist where, in 30 % of the training
# episodes, one agent stops for good at a random step (its rows leave TD3's losses), and each agent also observes its
# neighbours' velocities of the last step (a stopped neighbour looks unlike one that flies). Five seeds, IQM / worst
# (docs/notes/crowds.md): Fig. 7 95.6 / 91.1, grid-25 94.6 / 90.6, two failing on diamond-10 98.1 / 97.3 (1,000
# episodes); grid-49 85.8 / 81.0, three of fifteen failing 92.7 / 90.0, ten of fifty 72.2 / 65.0 (200). Not shipped:
# it misses the failure bars, and the generalist's own three seeds fly those rows about as well (89.5-91.5, 58.0-81.5 %).
defaults:
  - generalist
env:
  failure_prob: 0.3         # without the velocities, failures in training cost the lattices (grid-49 86.3 %, five seeds)
  observed_velocities: true
