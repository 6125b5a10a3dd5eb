# Profile `smoke`: the budgets and grids of `reproduce` (the paper's figures), `compare` and `reproduce uavs`.
# Budgets are environment steps; each learner's settings are --set overrides of its section.
description: "CI plumbing in minutes (tiny budgets on a small scenario)"
reproduce:
  seeds: 2
  default_users: 3
  users: [3, 4]
  jitters: [0.5, 5.0]
  tasks:
  - [1000000.0, 1250000.0]
  - [1500000.0, 1750000.0]
  sweep_seeds: 1
  sweep_grid:
    ppo:
      learning_rate: [0.0003, 0.003]
      n_steps: [16]
    a2c:
      learning_rate: [0.0007]
      n_steps: [5, 20]
  common: [scenario.num_slots=8, run.total_steps=160, run.eval_every=80, run.eval_episodes=2, run.checkpoint_every=100000,
    run.log_every=50]
  learners:
    redq: [redq.random_steps=60, redq.utd_ratio=1, redq.batch_size=32, redq.hidden_sizes=32, redq.num_critics=3, redq.buffer_size=500]
    ppo: [ppo.batch_size=32, ppo.n_epochs=2, ppo.hidden_sizes=32, ppo.copies=2]
    a2c: [a2c.hidden_sizes=32, a2c.copies=2]
    reference: [reference.gamma_points=21, reference.cpu_units=12, reference.move_points=3]
compare:
  seeds: 2
  common: [scenario.num_users=3, scenario.num_slots=10, run.total_steps=300, run.eval_every=150, run.eval_episodes=2, run.checkpoint_every=100000,
    run.log_every=50]
  learners:
    redq: [redq.random_steps=100, redq.utd_ratio=1, redq.batch_size=32, redq.hidden_sizes=32, redq.num_critics=3, redq.buffer_size=1000]
    ma-redq: [ma_redq.random_steps=100, ma_redq.utd_ratio=1, ma_redq.batch_size=32, ma_redq.hidden_sizes=32, ma_redq.num_critics=3,
      ma_redq.buffer_size=1000]
    ippo: [ippo.n_steps=16, ippo.batch_size=64, ippo.n_epochs=2, ippo.hidden_sizes=32, ippo.copies=2]
    ppo: [ppo.batch_size=32, ppo.n_epochs=2, ppo.hidden_sizes=32, ppo.copies=2]
    a2c: [a2c.hidden_sizes=32, a2c.copies=2]
uavs:
  uav_counts: [1, 2, 3]
  methods: [ma-redq, redq]
  seeds: 2
  users: 4
  common: [scenario.num_slots=10, run.total_steps=200, run.eval_every=200, run.eval_episodes=2, run.checkpoint_every=100000,
    run.log_every=50]
  learner: [random_steps=60, utd_ratio=1, batch_size=32, hidden_sizes=32, num_critics=3, buffer_size=500]
