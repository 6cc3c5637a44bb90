# The formation task under VMAS physics (formation/envs/vmas_env.py): the native env's keys and values,
# stepped by VMAS. Schema: formation.config.schema.EnvConfig (env.vmas: VmasConfig). Without contacts and
# with kinematic dynamics it is the native env exactly (tests/test_vmas_env.py).
defaults:
  - default
  - _self_

backend: vmas              # native: formation/envs/native.py (env.vmas.* in env/default.yaml set the physics)
