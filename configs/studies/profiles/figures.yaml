# Profile `figures`: the paper's figures at the recipe that reports/calibration chose for the REDQ family (REDQ and
# the schemes it learns: random move, without compression, untreated, conventional): G = 10 critic updates a step,
# 24,000 steps, float32: 63% of the converged recipe's critic updates (G = 20, 20,000 steps). Every learner trains
# the same 24,000 steps (equal budgets in environment steps): PPO and A2C too, tuned by a sweep at this budget on a
# grid one step wider than the converged profile's where its first pass chose an edge (PPO's learning rate 1e-2,
# A2C's 1e-4 and n_steps 2); both choices stayed inside the wider grid (reports/figures/sweep.csv). 5 training seeds
# at the headline point (K = 15), 3 elsewhere; the several-UAV extension (`reproduce uavs`) at the same recipe,
# 3 seeds. Budgets are environment steps; each learner's settings are --set overrides of its section. Its report:
# reports/figures/.
description: "the paper's figures: 24,000 steps, REDQ-family G = 10 (calibrated), 5 seeds at K = 15, 3 elsewhere"
reproduce:
  seeds: 3
  headline_seeds: 5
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
      learning_rate: [0.0003, 0.001, 0.003, 0.01]
      n_steps: [16, 64, 256]
    a2c:
      learning_rate: [0.0001, 0.0003, 0.0007, 0.003]
      n_steps: [2, 5, 20, 80]
  common: [run.total_steps=24000, run.eval_every=2000, run.eval_episodes=10, run.checkpoint_every=2000, run.log_every=500]
  learners:
    redq: [redq.utd_ratio=10, redq.precision=float32]
uavs:
  uav_counts: [1, 2, 3]
  methods: [ma-redq, redq]
  seeds: 3
  users: 30
  common: [run.total_steps=24000, run.eval_every=2000, run.eval_episodes=10, run.checkpoint_every=2000, run.log_every=500]
  learner: [utd_ratio=10, precision=float32]
