# The formation task under VMAS physics with a velocity loop (sim-to-sim, docs/vmas.md): VMAS's VelocityController
# turns each commanded velocity into a force on a unit mass with drag, so an agent lags and overshoots as a real
# vehicle does. Schema: formation.config.schema.EnvConfig (env.vmas: VmasConfig).
defaults:
  - vmas
  - _self_

vmas:
  dynamics: pid            # VMAS's VelocityController (kinematic: the force that makes the velocity the command)
