# `marl-mec compare hybrid --profile converged`: the hybrid learner (REDQ learns the UAV's displacement, the
# reference's slot solver makes every user's decision) against the optimisation reference and REDQ at K = 15. The
# hybrid runs at the recipe calibrated for REDQ (G = 5 critic updates a step, reports/calibration/), in float32
# (pinned, as the figures profile pins it); REDQ is the converged study's (G = 20, in the bfloat16 the
# converged profile pins: its runs in reports/converged, reused). Its report: reports/hybrid/.
description: "the hybrid learner against the optimisation reference and REDQ, K = 15"
title: learned flight, solved slots
variants:
  hybrid:
    label: hybrid (learned flight, solved slots), G = 5
    algo: hybrid
    settings: [hybrid.utd_ratio=5, hybrid.precision=float32]
  redq:
    label: REDQ (single agent), G = 20
    algo: redq
    settings: []
claims:
- {better: hybrid, worse: reference, paper: ''}
- {better: hybrid, worse: redq, paper: ''}
- {better: redq, worse: reference, paper: ''}
