# Sweep jobs on a SLURM cluster: python train.py -m hydra/launcher=slurm seed=0,1,2
# (try it locally with hydra/launcher=submitit_local)
defaults:
  - submitit_slurm
timeout_min: 120
cpus_per_task: 4
gpus_per_node: 0
mem_gb: 16
tasks_per_node: 1
nodes: 1
