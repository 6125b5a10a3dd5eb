# `marl-mec compare algorithms`: its variants (label, learner, extra settings), its figure's title and the
# orderings it claims ("better uses less energy than worse"), with the paper's figure where it gives one.
description: "REDQ vs PPO vs A2C (the paper's headline)"
title: REDQ against PPO and A2C
variants:
  redq:
    label: REDQ (proposed)
    algo: redq
    settings: []
  ppo:
    label: PPO
    algo: ppo
    settings: []
  a2c:
    label: A2C
    algo: a2c
    settings: []
claims:
- {better: redq, worse: ppo, paper: 21.9% less}
- {better: redq, worse: a2c, paper: 35.4% less}
- {better: ppo, worse: a2c, paper: 17.3% less (implied)}
