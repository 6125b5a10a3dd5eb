# Energy against the number of users K (the profile's `users` grid), one line per method.
description: "energy against K, the learners and two schemes"
order: 2  # the paper's Section IV order
plot: lines
x: users
methods: [redq, ppo, a2c, random_move, no_compression]
xlabel: number of users K
panels:
  - {name: users, title: energy vs users}
