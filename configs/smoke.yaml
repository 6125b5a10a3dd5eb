# A run that touches every part of the pipeline (random steps, learning updates, evaluation, a checkpoint,
# TensorBoard, summary) in well under a minute on a laptop CPU. For CI and for trying the tools out.
scenario:
  num_users: 15
run:
  algo: redq
  total_steps: 400
  seed: 0
  eval_every: 200
  eval_episodes: 2
  checkpoint_every: 200
  log_every: 50
  threads: 1
  redq:
    utd_ratio: 2
    random_steps: 150
    batch_size: 64
    buffer_size: 2000
  ma_redq:  # the same settings, so that --algo ma-redq on this file learns within its 400 steps
    utd_ratio: 2
    random_steps: 150
    batch_size: 64
    buffer_size: 2000
