# @package _global_
# The generalist trained with failing agents (docs/notes/crowds.md): experiment=generalist where, in 30 % of the training
# episodes, one agent stops for good at a random step (its rows leave TD3's losses), and each agent also observes its
# neighbours' velocities of the last step (a stopped neighbour looks unlike one that flies). Five seeds against the
# generalist's recipe, IQM / worst: Fig. 7 95.1 / 94.5 (93.1 / 88.2), grid-49 91.3 / 85.5 (90.7 / 75.0), grid-25
# 95.8 / 93.3 (96.1 / 88.5). Not shipped: no model card yet.
defaults:
  - generalist
env:
  failure_prob: 0.3         # without the velocities, failures in training cost the lattices (grid-49 86.3 %, five seeds)
  observed_velocities: true
