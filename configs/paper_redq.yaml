# The paper scenario trained with REDQ at the paper's hyperparameters (docs/learners.md) for 40,000 steps, G = 20.
# precision: auto runs bfloat16 autocast where the CPU has AVX512-BF16 or AMX (about 40 min on 2 such cores).
scenario: {}
run:
  algo: redq
  total_steps: 40000
  eval_every: 2000
  eval_episodes: 10
  checkpoint_every: 2000
  log_every: 500
  threads: 2
