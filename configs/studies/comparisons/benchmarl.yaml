# `marl-mec compare benchmarl --profile converged`: the single- vs multi-agent question with BenchMARL's learners
# (pip install -e '.[benchmarl]') beside this project's. BenchMARL's learners run at BenchMARL's defaults
# (run.benchmarl), and with one tuned setting each, the learning rate: at the defaults' 5e-5 MAPPO and IPPO end
# 20,000 steps worse than uniform random actions (seed 0: 26.0 J each, against 16.7 J), still near the middle of the
# action box where it starts. The tuned rates are this project's own tuned ones, not a sweep of BenchMARL's: 1e-3 for
# the PPO learners (SB3 PPO's, from its sweep), 3e-4 for the off-policy ones (between REDQ's actor and critic rates,
# 1e-4 and 1e-3). REDQ, MA-REDQ and IPPO are the converged study's runs, reused (reports/converged; the converged profile
# pins the bfloat16 REDQ and MA-REDQ were trained in). Its report: reports/benchmarl/.
description: "REDQ, MA-REDQ and IPPO against BenchMARL's MAPPO, IPPO, MASAC and MADDPG"
title: this project's learners and BenchMARL's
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
  benchmarl-mappo-lr:
    label: MAPPO (BenchMARL, lr 1e-3)
    algo: benchmarl-mappo
    settings: [run.benchmarl.lr=0.001]
  benchmarl-ippo-lr:
    label: IPPO (BenchMARL, lr 1e-3)
    algo: benchmarl-ippo
    settings: [run.benchmarl.lr=0.001]
  benchmarl-masac-lr:
    label: MASAC (BenchMARL, lr 3e-4)
    algo: benchmarl-masac
    settings: [run.benchmarl.lr=0.0003]
  benchmarl-maddpg-lr:
    label: MADDPG (BenchMARL, lr 3e-4)
    algo: benchmarl-maddpg
    settings: [run.benchmarl.lr=0.0003]
claims:
- {better: ma-redq, worse: benchmarl-masac, paper: ''}
- {better: ma-redq, worse: benchmarl-mappo, paper: ''}
- {better: ma-redq, worse: benchmarl-maddpg, paper: ''}
- {better: redq, worse: benchmarl-masac, paper: ''}
- {better: benchmarl-mappo, worse: benchmarl-ippo, paper: ''}
- {better: benchmarl-masac, worse: benchmarl-mappo, paper: ''}
- {better: ma-redq, worse: benchmarl-masac-lr, paper: ''}
- {better: ma-redq, worse: benchmarl-mappo-lr, paper: ''}
- {better: ma-redq, worse: benchmarl-maddpg-lr, paper: ''}
- {better: benchmarl-masac-lr, worse: benchmarl-masac, paper: ''}
- {better: benchmarl-mappo-lr, worse: benchmarl-mappo, paper: ''}
