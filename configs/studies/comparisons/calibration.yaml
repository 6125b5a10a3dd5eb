# `marl-mec compare calibration --profile converged`: cheaper REDQ recipes against the converged study's REDQ
# (G = 20 critic updates a step, 20,000 steps; its five runs are the ones committed in reports/converged, trained
# in bfloat16, the precision the profile pins for it, so they are reused, not trained again). The candidates run in
# float32 (pinned: they were trained so on an AVX2 machine, and "auto" would train them anew in bfloat16 on one with
# native bf16). G = 10 at 20,000 steps was added on 2026-12-21, once
# G = 5 at 20,000 steps had missed both the 2% and the deadlines (its first 12,000 steps are G = 10 at 12k's, so
# those runs, checkpoints and all, are extended). G = 10 at 24,000 steps was added on 2026-12-21, once G = 10 at
# 20,000 steps had ended +2.1% above G = 20 (its mean, against the 2% limit) and still falling: 63% of G = 20's
# critic updates (its first 20,000 steps are G = 10 at 20k's, extended where their checkpoints are at hand). A recipe
# of more steps sets the figures' budget in steps for every learner (PPO and A2C too: equal steps).
# Its report: reports/calibration/.
description: "REDQ recipes cheaper than G = 20 x 20,000 steps against the converged runs"
title: cheaper REDQ recipes against the converged one
variants:
  g2_20k:
    label: REDQ, G = 2, 20k steps
    algo: redq
    settings: [redq.utd_ratio=2, redq.precision=float32]
  g5_12k:
    label: REDQ, G = 5, 12k steps
    algo: redq
    settings: [redq.utd_ratio=5, run.total_steps=12000, redq.precision=float32]
  g5_20k:
    label: REDQ, G = 5, 20k steps
    algo: redq
    settings: [redq.utd_ratio=5, redq.precision=float32]
  g10_12k:
    label: REDQ, G = 10, 12k steps
    algo: redq
    settings: [redq.utd_ratio=10, run.total_steps=12000, redq.precision=float32]
  g10_20k:
    label: REDQ, G = 10, 20k steps
    algo: redq
    settings: [redq.utd_ratio=10, redq.precision=float32]
  g10_24k:
    label: REDQ, G = 10, 24k steps
    algo: redq
    settings: [redq.utd_ratio=10, run.total_steps=24000, redq.precision=float32]
  g20_20k:
    label: REDQ, G = 20, 20k steps (converged)
    algo: redq
    settings: [redq.utd_ratio=20]
claims:
- {better: g20_20k, worse: g2_20k, paper: ''}
- {better: g20_20k, worse: g5_12k, paper: ''}
- {better: g20_20k, worse: g5_20k, paper: ''}
- {better: g20_20k, worse: g10_12k, paper: ''}
- {better: g20_20k, worse: g10_20k, paper: ''}
- {better: g20_20k, worse: g10_24k, paper: ''}
calibrate: {against: g20_20k, tolerance: 0.02}
