"""The run settings: budget, evaluation, checkpoints, logging, device, and every learner's section."""

from __future__ import annotations

from dataclasses import dataclass, field

from marl_mec.config.learners import (
    A2cConfig,
    BenchmarlConfig,
    HybridConfig,
    IppoConfig,
    MaRedqConfig,
    PpoConfig,
    RedqConfig,
    ReferenceConfig,
)
from marl_mec.config.schema import param

ALGOS = (
    "redq",
    "ma-redq",
    "ippo",
    "ppo",
    "a2c",
    "reference",
    "hybrid",
    "benchmarl-mappo",
    "benchmarl-ippo",
    "benchmarl-masac",
    "benchmarl-isac",
    "benchmarl-maddpg",
    "benchmarl-iddpg",
)  # the learner registry (marl_mec.algos.registry) must list exactly these


@dataclass(frozen=True)
class RunConfig:
    """What a training run does: budget, evaluation, checkpoints, logging, device."""

    algo: str = param("redq", choices=ALGOS, doc="learner (marl_mec.algos.registry)")
    env: str = param("marl_mec", doc="'marl_mec' (the scenario above, single-agent MDP) or a Gymnasium id")
    total_steps: int = param(40000, lo=1, doc="environment steps")
    time_budget_s: float = param(
        0.0,
        lo=0,
        unit="s",
        doc="seconds of training (collection, updates, evaluations) on run.time_clock after which the run ends on the "
        "step it is on, evaluated there, its summary saying how many steps it took (0: none; run.total_steps still caps)",
    )
    time_clock: str = param(
        "wall",
        choices=("wall", "cpu"),
        doc="the clock run.time_budget_s counts: 'wall' (wall-clock seconds) or 'cpu' (this process's CPU seconds over "
        "all its threads: core-seconds, not charged while the run waits for a core it shares with other work)",
    )
    seed: int = param(0, lo=0, hi=2**31 - 1, doc="run seed")
    eval_every: int = param(5000, lo=1, doc="environment steps between evaluations")
    eval_episodes: int = param(5, lo=1, hi=1000, doc="evaluation episodes")
    eval_seed: int = param(10_000, lo=0, hi=2**31 - 1, doc="first evaluation seed (seeds eval_seed + i)")
    checkpoint_every: int = param(10000, lo=1, doc="environment steps between checkpoints")
    log_every: int = param(1000, lo=1, doc="environment steps between loss logs")
    device: str = param("cpu", choices=("cpu", "cuda", "auto"), doc="torch device")
    threads: int = param(1, lo=0, hi=256, doc="torch threads (0 keeps torch's default)")
    progress: bool = param(True, doc="show a tqdm progress bar")
    num_envs: int = param(1, lo=1, hi=65536, doc="B, scenarios collected together from the batched core per step")
    redq: RedqConfig = field(default_factory=RedqConfig)
    ma_redq: MaRedqConfig = field(default_factory=MaRedqConfig)
    ippo: IppoConfig = field(default_factory=IppoConfig)
    ppo: PpoConfig = field(default_factory=PpoConfig)
    a2c: A2cConfig = field(default_factory=A2cConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    hybrid: HybridConfig = field(default_factory=HybridConfig)
    benchmarl: BenchmarlConfig = field(default_factory=BenchmarlConfig)
