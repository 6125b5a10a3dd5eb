# `marl-mec compare formulations`: its variants (label, learner, extra settings), its figure's title and the
# orderings it claims ("better uses less energy than worse"), with the paper's figure where it gives one.
description: "single-agent REDQ vs MA-REDQ vs IPPO"
title: single- vs multi-agent formulations
variants:
  redq:
    label: REDQ (single agent)
    algo: redq
    settings: []
  ma-redq:
    label: MA-REDQ (CTDE)
    algo: ma-redq
    settings: []
  ippo:
    label: IPPO (shared PPO)
    algo: ippo
    settings: []
claims:
- {better: ma-redq, worse: redq, paper: (the mission's question)}
- {better: ma-redq, worse: ippo, paper: ''}
- {better: redq, worse: ippo, paper: ''}
