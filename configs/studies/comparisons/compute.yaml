# `marl-mec compare compute --profile converged`: learners at equal compute instead of equal samples. Each is given
# the core-seconds one REDQ run took at the converged study's recipe (G = 20, 20,000 steps: 2,640 s a run,
# reports/converged/algorithms/table.md, alone on one thread) as a budget of CPU seconds (run.time_budget_s on
# run.time_clock=cpu: core-seconds, so a run that shares its cores with other work is charged only for the seconds it
# computes), and takes as many environment steps as fit (run.total_steps only caps them); evaluations are spaced for
# about 20 a run at each learner's rate and count in its budget. Its report: reports/compute/.
# Core-seconds are only comparable on one kind of machine: the converged REDQ runs (`redq`, reused) trained in
# bfloat16 on a machine with native bfloat16 (AMX), where REDQ takes 2.5x the steps a core-second it takes on an
# AVX2-only one (reports/bench: 10.4 against 4.1 steps/s, one thread), so at equal core-seconds it is the budgeted
# `redq_cpu` (the converged recipe, capped at its 20,000 steps, float32 pinned: the fast kind without native
# bfloat16) that the claims compare, trained where the others are; `redq` stays as the equal-samples row.
description: "REDQ, PPO, A2C, IPPO and the hybrid at REDQ's converged core-seconds, K = 15"
title: learners at equal compute (2,640 core-seconds a run)
curves: [steps, seconds]
variants:
  redq:
    label: REDQ, G = 20, 20k steps (converged, native bf16)
    algo: redq
    settings: []
  redq_cpu:
    label: REDQ, G = 20, 2,640 s
    algo: redq
    settings: [redq.precision=float32, run.time_budget_s=2640, run.time_clock=cpu]
  ppo:
    label: PPO, 2,640 s
    algo: ppo
    settings: [run.time_budget_s=2640, run.time_clock=cpu,
      run.total_steps=50000000, run.eval_every=250000, run.checkpoint_every=1000000]
  a2c:
    label: A2C, 2,640 s
    algo: a2c
    settings: [run.time_budget_s=2640, run.time_clock=cpu,
      run.total_steps=50000000, run.eval_every=400000, run.checkpoint_every=1000000]
  ippo:
    label: IPPO, 2,640 s
    algo: ippo
    settings: [run.time_budget_s=2640, run.time_clock=cpu,
      run.total_steps=5000000, run.eval_every=20000, run.checkpoint_every=100000]
  hybrid:
    label: hybrid, G = 5, 2,640 s
    algo: hybrid
    settings: [hybrid.utd_ratio=5, hybrid.precision=float32, run.time_budget_s=2640, run.time_clock=cpu,
      run.total_steps=1000000, run.eval_every=4000, run.checkpoint_every=4000]
claims:
- {better: hybrid, worse: redq_cpu, paper: ''}
- {better: redq_cpu, worse: ppo, paper: ''}
- {better: redq_cpu, worse: a2c, paper: ''}
- {better: redq_cpu, worse: ippo, paper: ''}
- {better: hybrid, worse: reference, paper: ''}
# The ranking's neighbours, added once IPPO's three seeds ended below REDQ's (2026-12-22): the claims above test the
# orderings the study set out to test; these two say whether the ranking by mean is significant where it was not
# foreseen.
- {better: ippo, worse: redq_cpu, paper: ''}
- {better: hybrid, worse: ippo, paper: ''}
