# @package _global_
# One policy for any team (docs/generalist.md): teams of 3-12 agents in six shapes, drawn per episode
# inside one batched env, with the default recipe (the slot observation, each agent in its own axes,
# hold + slot bonus + near-miss ramp, swap slots, the paired test), which depends on no N.
# What it changes: the mixture, greedy slots in training, a larger batch and buffer for 12 agent slots, 1.4 M frames, and checkpoints
# often enough for experiments/generalist_scaling.py. The policy under policies/generalist/ is such a run's.
defaults:
  - override /formation: mixed
env:
  num_envs: 24                    # the shipped generalist's collection: 24 envs x 10 steps x 2 updates a step (docs/generalist.md,
                                  # "v4: 24 sub-envs"); the defaults' 48 x 5 x 4 gives the same updates per frame, not yet measured here
  max_steps: 150                  # what the shipped generalist trained with (null, from the mixture's largest trip, gives 179)
  train_slot_assignment: greedy   # trained on greedy slots, evaluated and deployed with swap slots: greedy's crossing paths teach the
                                  # avoidance that Fig. 7 and failing agents need (swap in training: Fig. 7 58.6 %, v8; greedy: 94.4 %, v10)
algo:
  updates_per_step: 2.0
  batch_size: 512           # agent rows per update, absent ones included (about 40 % of them)
  buffer_size: 4000000      # agent rows: 333k env transitions of 12 agent slots, the same history as V-3's 1M / 3
run:
  steps_per_batch: 10
  total_frames: 1400000     # per seed: v10's frames in its hour on an AMD EPYC (Fig. 7 94.4 %); frames, not minutes, so that a
                            # seed's policy does not depend on the host's load (the hour gave 1.03-1.38 M frames)
  time_limit_minutes: 120   # the safety net
  stop_success: 0           # the whole budget: the training mixture is learnt long before what the card measures (unseen sizes, Fig. 7)
  checkpoint_every_frames: 192000  # each seed's frames_*.pt: what experiments/generalist_scaling.py plays on fixed teams
  keep_checkpoints: 40
