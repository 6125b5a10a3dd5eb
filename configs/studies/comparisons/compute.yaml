# `marl-mec compare compute --profile converged`: learners at equal compute instead of equal samples. Each is given
# the core-seconds one REDQ run took at the converged study's recipe (G = 20, 20,000 steps: 2,640 s a run,
# reports/converged/algorithms/table.md, alone on one thread) as a budget of CPU seconds (run.time_budget_s on
# run.time_clock=cpu: core-seconds, so a run that shares its cores with other work is charged only for the seconds it
# computes), and takes as many environment steps as fit (run.total_steps only caps them); evaluations are spaced for
# about 20 a run at each learner's rate and count in its budget. REDQ is the converged study's runs, reused (bfloat16, pinned by the profile, on a machine
# with native bfloat16: on one without it the same runs take longer, so the others' budgets are, if anything, the
# tighter). Its report: reports/compute/.
description: "PPO, A2C, IPPO and the hybrid at REDQ's converged core-seconds, K = 15"
title: learners at equal compute (2,640 core-seconds a run)
curves: [steps, seconds]
variants:
  redq:
    label: REDQ, G = 20, 20k steps (converged)
    algo: redq
    settings: []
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
- {better: hybrid, worse: redq, paper: ''}
- {better: redq, worse: ppo, paper: ''}
- {better: redq, worse: a2c, paper: ''}
- {better: redq, worse: ippo, paper: ''}
- {better: hybrid, worse: reference, paper: ''}
