# Profile `converged`: the budgets and grids of `reproduce` (the paper's figures), `compare` and `reproduce uavs`.
# Budgets are environment steps; each learner's settings are --set overrides of its section.
description: "20,000 steps, REDQ-family G = 20, 5 seeds (utd: 3), K = 15"
reproduce:
  seeds: 5
  default_users: 15
  users: [9, 11, 13, 15, 17]
  jitters: [0.5, 1.0, 2.0, 3.0, 4.0, 5.0]
  tasks:
  - [1000000.0, 1250000.0]
  - [1250000.0, 1500000.0]
  - [1500000.0, 1750000.0]
  - [1750000.0, 2000000.0]
  - [2000000.0, 2250000.0]
  sweep_seeds: 2
  sweep_grid:
    ppo:
      learning_rate: [0.0003, 0.001, 0.003]
      n_steps: [16, 64, 256]
    a2c:
      learning_rate: [0.0003, 0.0007, 0.003]
      n_steps: [5, 20, 80]
  common: [run.total_steps=20000, run.eval_every=2000, run.eval_episodes=10, run.checkpoint_every=2000, run.log_every=500]
  learners: {}
compare:
  seeds: 5
  seeds_by_comparison: {utd: 3, compute: 3}
  common: [run.total_steps=20000, run.eval_every=2000, run.eval_episodes=10, run.checkpoint_every=2000, run.log_every=500]
  # the converged study's REDQ family trained in bfloat16 autocast (on a machine with native bf16): pinned, so that
  # its runs (reports/converged) are reused on any machine, where "auto" would resolve to float32 and train anew
  learners:
    redq: [redq.precision=bfloat16]
    ma-redq: [ma_redq.precision=bfloat16]
