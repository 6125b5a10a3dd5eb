# Profile `quick`: the budgets and grids of `reproduce` (the paper's figures), `compare` and `reproduce uavs`.
# Budgets are environment steps; each learner's settings are --set overrides of its section.
description: "reproduce: the paper's grids, 4,000 steps, REDQ G = 2, 3 seeds (all in about an hour\
  \ on 2 cores); compare: K = 15, 8,000 steps, G = 5, 3 seeds"
reproduce:
  seeds: 3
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
  common: [run.total_steps=4000, run.eval_every=1000, run.eval_episodes=5, run.checkpoint_every=2000, run.log_every=500]
  learners:
    redq: [redq.random_steps=1000, redq.utd_ratio=2]
compare:
  seeds: 3
  common: [run.total_steps=8000, run.eval_every=1000, run.eval_episodes=5, run.checkpoint_every=2000, run.log_every=500]
  learners:
    redq: [redq.random_steps=1000, redq.utd_ratio=5]
    ma-redq: [ma_redq.random_steps=1000, ma_redq.utd_ratio=5]
    ippo: [ippo.n_steps=128, ippo.copies=4]
uavs:
  uav_counts: [1, 2, 3]
  methods: [ma-redq, redq]
  seeds: 3
  users: 30
  common: [run.total_steps=5000, run.eval_every=1000, run.eval_episodes=5, run.checkpoint_every=2500, run.log_every=500]
  learner: [random_steps=1000, utd_ratio=3]
