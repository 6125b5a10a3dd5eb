# `marl-mec compare precision`: its variants (label, learner, extra settings), its figure's title and the
# orderings it claims ("better uses less energy than worse"), with the paper's figure where it gives one.
description: "REDQ in float32 vs bfloat16 autocast"
title: REDQ in float32 and bfloat16
variants:
  float32:
    label: REDQ, float32
    algo: redq
    settings: [redq.precision=float32]
  bfloat16:
    label: REDQ, bfloat16 autocast
    algo: redq
    settings: [redq.precision=bfloat16]
claims:
- {better: bfloat16, worse: float32, paper: ''}
