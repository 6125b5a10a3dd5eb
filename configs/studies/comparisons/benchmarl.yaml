# `marl-mec compare benchmarl --profile converged`: the single- vs multi-agent question with BenchMARL's learners
# (pip install -e '.[benchmarl]') beside this project's. BenchMARL's learners run at BenchMARL's defaults
# (run.benchmarl). REDQ, MA-REDQ and IPPO are the converged study's runs, reused (reports/converged; REDQ and MA-REDQ
# pin the bfloat16 they were trained in). Its report: reports/benchmarl/.
description: "REDQ, MA-REDQ and IPPO against BenchMARL's MAPPO, IPPO, MASAC and MADDPG"
title: this project's learners and BenchMARL's
variants:
  redq:
    label: REDQ (single agent)
    algo: redq
    settings: [redq.precision=bfloat16]
  ma-redq:
    label: MA-REDQ (CTDE)
    algo: ma-redq
    settings: [ma_redq.precision=bfloat16]
  ippo:
    label: IPPO (SB3, shared)
    algo: ippo
    settings: []
  benchmarl-mappo:
    label: MAPPO (BenchMARL)
    algo: benchmarl-mappo
    settings: []
  benchmarl-ippo:
    label: IPPO (BenchMARL)
    algo: benchmarl-ippo
    settings: []
  benchmarl-masac:
    label: MASAC (BenchMARL)
    algo: benchmarl-masac
    settings: []
  benchmarl-maddpg:
    label: MADDPG (BenchMARL)
    algo: benchmarl-maddpg
    settings: []
claims:
- {better: ma-redq, worse: benchmarl-masac, paper: ''}
- {better: ma-redq, worse: benchmarl-mappo, paper: ''}
- {better: ma-redq, worse: benchmarl-maddpg, paper: ''}
- {better: redq, worse: benchmarl-masac, paper: ''}
- {better: benchmarl-mappo, worse: benchmarl-ippo, paper: ''}
- {better: benchmarl-masac, worse: benchmarl-mappo, paper: ''}
