# `marl-mec compare utd`: its variants (label, learner, extra settings), its figure's title and the
# orderings it claims ("better uses less energy than worse"), with the paper's figure where it gives one.
description: "REDQ at G = 5, 10, 20"
title: REDQ's update-to-data ratio G
variants:
  redq_g5:
    label: REDQ, G = 5
    algo: redq
    settings: [redq.utd_ratio=5]
  redq_g10:
    label: REDQ, G = 10
    algo: redq
    settings: [redq.utd_ratio=10]
  redq_g20:
    label: REDQ, G = 20
    algo: redq
    settings: [redq.utd_ratio=20]
claims:
- {better: redq_g20, worse: redq_g10, paper: ''}
- {better: redq_g20, worse: redq_g5, paper: ''}
- {better: redq_g10, worse: redq_g5, paper: ''}
