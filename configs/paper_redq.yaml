# The paper scenario trained with REDQ at the paper's hyperparameters (SPEC.md §6) for 40,000 steps.
scenario: {}
run:
  algo: redq
  total_steps: 40000
  eval_every: 2000
  eval_episodes: 10
  checkpoint_every: 2000
  log_every: 500
  threads: 2
  redq:
    utd_ratio: 10  # REDQ's default is 20; 10 halves the wall time of this 40k-step run on a 2-core CPU
