# REDQ on Gymnasium's Pendulum-v1: the slow sanity check of the learner (tests/test_slow.py).
# Pendulum needs the long-horizon discount of the REDQ paper, not the MEC paper's 0.9.
run:
  env: Pendulum-v1
  total_steps: 5000
  eval_every: 1000
  eval_episodes: 10
  checkpoint_every: 5000
  log_every: 500
  threads: 1
  redq:
    discount: 0.99
    random_steps: 1000
    actor_lr: 3.0e-4
    critic_lr: 3.0e-4
    alpha_lr: 3.0e-4
    hidden_sizes: 256
