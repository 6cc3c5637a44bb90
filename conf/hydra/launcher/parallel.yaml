# Sweep jobs in parallel on this machine: python train.py -m hydra/launcher=parallel seed=0,1
defaults:
  - joblib
n_jobs: 2                      # one job per core here; each job should then use run.threads=1
