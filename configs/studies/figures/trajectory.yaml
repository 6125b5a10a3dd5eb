# One evaluation episode (the first evaluation seed, training seed 0) of each method and of the reference:
# planned positions in 3-D and from above, users and the base station marked.
description: "the UAV's path in one episode"
order: 5  # the paper's Section IV order
plot: trajectory
methods: [redq, conventional]
title: UAV trajectories
