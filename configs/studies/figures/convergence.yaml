# Fig. convergence: evaluation energy against environment steps at the default K, mean and 95% bootstrap band
# over training seeds, with the optimisation reference and uniform random as lines.
description: "energy against environment steps, REDQ, PPO, A2C"
order: 1  # the paper's Section IV order
plot: convergence
methods: [redq, ppo, a2c]
title: convergence
