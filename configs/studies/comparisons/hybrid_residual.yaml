# `marl-mec compare hybrid_residual --profile converged`: the hybrid learner with a residual flight against the
# optimisation reference at K = 15. The learned flight of `hybrid` ends 2.2% above the reference (reports/hybrid/),
# whose greedy flight is within 0.8% of the best any flight can do on the cost it flies by (best_flight.py there):
# learning a flight from scratch has to find nearly the greedy flight before it can gain anything. The residual
# flight starts there: the actor's action, times hybrid.residual_scale = 0.25 (at most 7.5 m a slot), is added to
# the reference's greedy move and each move is kept inside the robust ball (the speed chance constraint the greedy
# moves run at the edge of), so the policy is the reference at a correction of zero and learns only the correction.
# Its random warm-up is shorter (2,000 steps of random corrections around the greedy flight) and its
# budget half the hybrid's (10,000 steps); G = 5 and float32 as the hybrid's. `hybrid` is reports/hybrid's runs and
# `redq` the converged study's (reports/converged), reused. Its report: reports/hybrid_residual/.
description: "the hybrid with a residual flight (a learned correction to the greedy one) against the reference, K = 15"
title: learned correction to the greedy flight, solved slots
variants:
  residual:
    label: hybrid, residual flight (scale 0.25), G = 5, 10k steps
    algo: hybrid
    settings: [hybrid.utd_ratio=5, hybrid.precision=float32, hybrid.residual_scale=0.25, hybrid.random_steps=2000, run.total_steps=10000]
  hybrid:
    label: hybrid (learned flight, solved slots), G = 5
    algo: hybrid
    settings: [hybrid.utd_ratio=5, hybrid.precision=float32]
  redq:
    label: REDQ (single agent), G = 20
    algo: redq
    settings: []
claims:
- {better: residual, worse: reference, paper: ''}
- {better: residual, worse: hybrid, paper: ''}
- {better: residual, worse: redq, paper: ''}
