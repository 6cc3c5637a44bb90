# The formation task under VMAS physics (formation/vmas_env.py): the native env's keys and values,
# stepped by VMAS. Schema: formation.config.EnvConfig (env.vmas: VmasConfig). Without contacts and
# with kinematic dynamics it is the native env exactly (tests/test_vmas_env.py).
defaults:
  - default
  - _self_

backend: vmas              # native: formation/env.py
vmas:
  dynamics: kinematic      # kinematic: the force that makes the velocity the command | pid: VMAS's VelocityController
  collisions: true         # contact forces: agents are discs of diameter reward.d_safe; obstacles colliding landmarks
  substeps: 1              # physics substeps per step (kinematic needs 1)
  pid_gains: [2.0, 6.0, 0.002]   # pid: gain, integral time, derivative time (VMAS's standard form)
  drag: 0.25               # pid: velocity damping per step
  max_force: 20.0          # pid: force bound
