# Energy against the task-size range D (the profile's `tasks` grid), grouped bars with the reference marked.
description: "energy against the task size"
order: 4  # the paper's Section IV order
plot: bars
x: task
methods: [redq, ppo, a2c, random_move, conventional]
xlabel: task size D (Mbit)
panels:
  - {name: task_size, title: energy vs task size}
