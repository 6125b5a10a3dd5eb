# `marl-mec compare hybrid_uavs --profile converged`: the hybrid learner against the optimisation reference with two
# UAVs and K = 30 users, where the reference's flight is weakest. With one UAV the reference's greedy flight (full
# robust speed towards the point cheapest for tasks of mean size, then hover) takes nearly all the flight is worth,
# and the hybrid ends 0.7-2% above it (reports/hybrid/, reports/compute/). With several UAVs the reference moves
# them one at a time, each one step ahead given the others' positions, with no plan of where each should end: a
# learned joint flight has something to gain there. The hybrid learns both UAVs' displacements (6 numbers) and the
# reference's slot solver assigns each user to its best UAV and solves one slot problem per UAV. Same recipe as the
# K = 15 study (G = 5, float32, 20,000 steps at the converged profile); the floors (random actions, the reference)
# are computed on this scenario. Not yet run.
description: "the hybrid against the optimisation reference with 2 UAVs, K = 30"
title: learned flight, solved slots, 2 UAVs and 30 users
variants:
  hybrid:
    label: hybrid (learned flight, solved slots), G = 5, M = 2, K = 30
    algo: hybrid
    settings: [scenario.num_users=30, scenario.num_uavs=2, hybrid.utd_ratio=5, hybrid.precision=float32]
claims:
- {better: hybrid, worse: reference, paper: ''}
