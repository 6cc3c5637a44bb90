# VMAS's own `navigation` scenario (a task nobody here wrote) through our trainer and evaluation, with
# BenchMARL's settings of it (benchmarl/conf/task/vmas/navigation.yaml, BenchMARL 1.5.2), for the side
# by side of benchmarks/benchmarl/. formation.n_agents sets its number of agents (3 by default, as
# BenchMARL's). Schema: formation.config.schema.EnvConfig; only backend, scenario(_kwargs), num_envs and
# max_steps apply to a VMAS scenario of VMAS's own. Metrics: the return, the episode length and
# scenario_done (every agent on its goal before the time limit).
defaults:
  - vmas
  - _self_

scenario: navigation
max_steps: 100             # BenchMARL's; a time-out is `truncated` here, so TD3 bootstraps through it
scenario_kwargs:
  collisions: true
  agents_with_same_goal: 1
  split_goals: false
  observe_all_goals: false
  shared_rew: false        # each agent its own distance shaping (VMAS's default is shared)
  lidar_range: 0.35
  agent_radius: 0.1
