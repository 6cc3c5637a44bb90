# IPPO: MAPPO's settings with a local value, one network on the agent's own observation (independent
# learners). Schema: formation.config.schema.PPOConfig.
defaults:
  - mappo
  - _self_

name: ippo
critic: local
