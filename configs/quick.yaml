# REDQ on the paper scenario with a budget that finishes in a few minutes on a laptop CPU (the README's main
# job). The full-length run is configs/paper_redq.yaml.
scenario: {}
run:
  algo: redq
  total_steps: 6000
  eval_every: 1000
  eval_episodes: 5
  checkpoint_every: 2000
  log_every: 250
  threads: 2
  redq:
    random_steps: 1000
    utd_ratio: 5
  ma_redq:  # the same settings, so that --algo ma-redq on this file learns on the same schedule
    random_steps: 1000
    utd_ratio: 5
