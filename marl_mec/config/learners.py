"""Each learner's section of the run settings (``run.redq``, ``run.ppo``, ...), in one place: the learner
registry (``marl_mec.algos.registry``) names the section each ``--algo`` reads."""

from __future__ import annotations

from dataclasses import dataclass

from marl_mec.config.schema import param


@dataclass(frozen=True)
class RedqConfig:
    """REDQ hyperparameters (docs/learners.md): the paper's values, REDQ's defaults where the paper is silent."""

    num_critics: int = param(10, lo=2, hi=100, doc="X, ensemble size", source="paper")
    num_target_min: int = param(2, lo=1, hi=100, doc="Y, target critics in the min", source="paper")
    utd_ratio: int = param(
        20, lo=1, hi=1000, doc="G, critic updates per environment step", source="REDQ default [decision]"
    )
    hidden_sizes: int = param(128, lo=1, hi=4096, doc="units per hidden layer", source="paper")
    num_hidden_layers: int = param(2, lo=1, hi=8, doc="hidden layers", source="paper")
    discount: float = param(0.9, lo=0, hi=1, doc="discount factor", source="paper")
    buffer_size: int = param(20000, lo=1, doc="replay capacity (transitions)", source="paper")
    batch_size: int = param(256, lo=1, hi=65536, doc="minibatch size", source="paper")
    actor_lr: float = param(1e-4, lo=0, lo_open=True, doc="actor Adam learning rate", source="paper")
    critic_lr: float = param(1e-3, lo=0, lo_open=True, doc="critic Adam learning rate", source="paper")
    alpha_lr: float = param(1e-3, lo=0, lo_open=True, doc="entropy weight learning rate", source="[decision]")
    polyak: float = param(
        0.995, lo=0, hi=1, hi_open=True, doc="target averaging coefficient", source="REDQ default [decision]"
    )
    init_alpha: float = param(1.0, lo=0, lo_open=True, doc="initial entropy weight", source="[decision]")
    random_steps: int = param(5000, lo=0, doc="initial uniform-random steps", source="REDQ default [decision]")
    target_entropy_scale: float = param(1.0, lo=0, doc="target entropy = -scale * dim(A)", source="REDQ default")
    precision: str = param(
        "auto",
        choices=("auto", "float32", "bfloat16"),
        doc="matmul precision of the networks' forward passes (bfloat16: autocast, fp32 weights and optimiser; "
        "auto: bfloat16 where the device has native bf16, AVX512-BF16/AMX or a CUDA GPU of compute "
        "capability 8+, else float32; config.yaml records the resolved one)",
    )
    compile: bool = param(
        False,
        doc="torch.compile the critic loss with its backward, and the targets' next-action "
        "draw (opt-in: faster updates after a first one that waits for compilation; its "
        "numbers differ from eager's in the last bits; needs a C++ compiler on CPU, "
        "Triton on CUDA)",
    )


@dataclass(frozen=True)
class MaRedqConfig(RedqConfig):
    """Multi-agent REDQ (docs/learners.md): REDQ's hyperparameters with decentralised actors and one centralised critic
    ensemble on the state and the joint action."""

    share_user_actor: bool = param(
        True,
        doc="one user actor shared by all users, with a one-hot user index "
        "(false: K independent user actors, held as one stacked ensemble)",
    )


@dataclass(frozen=True)
class HybridConfig(RedqConfig):
    """The hybrid learner (``--algo hybrid``): REDQ of these settings learning the UAVs' displacements alone, every
    slot's other decisions solved by the reference's slot solver (its grids: ``run.reference``)."""

    residual_scale: float = param(
        0.0,
        lo=0,
        hi=2,
        doc="0: the actor flies alone; > 0: a residual flight, the actor's action times this added to the "
        "reference's greedy flight (in the envs' [-1, 1] actions, then clipped), so that the policy starts at "
        "the reference's flight and learns a correction to it",
        source="[decision] (residual policy learning)",
    )


@dataclass(frozen=True)
class OnPolicyConfig:
    """What SB3's on-policy learners share: Gaussian ``MlpPolicy`` of the paper's sizes over ``copies`` scenarios
    stepped together. Budgets are environment steps."""

    learning_rate: float = param(3e-4, lo=0, lo_open=True, doc="optimiser learning rate", source="SB3 default")
    n_steps: int = param(64, lo=1, doc="rollout length per scenario copy", source="[decision]")
    discount: float = param(0.9, lo=0, hi=1, doc="discount factor", source="paper")
    gae_lambda: float = param(0.95, lo=0, hi=1, doc="GAE lambda", source="SB3 default")
    ent_coef: float = param(0.0, lo=0, doc="entropy bonus coefficient", source="SB3 default")
    hidden_sizes: int = param(128, lo=1, hi=4096, doc="units per hidden layer (policy and value)", source="paper")
    num_hidden_layers: int = param(2, lo=1, hi=8, doc="hidden layers", source="paper")
    copies: int = param(8, lo=1, hi=1024, doc="scenarios stepped together (one SB3 VecEnv over the batched core)")


@dataclass(frozen=True)
class A2cConfig(OnPolicyConfig):
    """SB3 A2C on the single-agent MDP. Learning rate and rollout length: the quick profile's sweep
    (``reports/reproduce_quick/sweep.csv``); the rest SB3's defaults."""

    learning_rate: float = param(3e-4, lo=0, lo_open=True, doc="RMSprop learning rate", source="quick sweep [decision]")
    n_steps: int = param(5, lo=1, doc="rollout length per scenario copy", source="quick sweep [decision]")
    gae_lambda: float = param(1.0, lo=0, hi=1, doc="GAE lambda", source="SB3 default")


@dataclass(frozen=True)
class PpoConfig(OnPolicyConfig):
    """SB3 PPO on the single-agent MDP. Learning rate and rollout length: the quick profile's sweep
    (``reports/reproduce_quick/sweep.csv``)."""

    learning_rate: float = param(1e-3, lo=0, lo_open=True, doc="Adam learning rate", source="quick sweep [decision]")
    n_steps: int = param(16, lo=1, doc="rollout length per scenario copy", source="quick sweep [decision]")
    batch_size: int = param(128, lo=2, doc="minibatch size", source="[decision]")
    n_epochs: int = param(10, lo=1, hi=100, doc="epochs per rollout", source="SB3 default")
    clip_range: float = param(0.2, lo=0, lo_open=True, doc="PPO clip range", source="SB3 default")


@dataclass(frozen=True)
class IppoConfig(PpoConfig):
    """Shared-policy PPO (SB3) over every agent through SuperSuit: padded observations and actions, an agent
    indicator. ``n_steps`` and ``batch_size`` count agent-steps, as SB3 sees them; budgets are environment steps."""

    learning_rate: float = param(3e-4, lo=0, lo_open=True, doc="Adam learning rate", source="SB3 default")
    n_steps: int = param(128, lo=1, doc="rollout length per agent and env copy (agent-steps)", source="[decision]")
    batch_size: int = param(256, lo=2, doc="minibatch size (agent-steps)", source="[decision]")
    copies: int = param(4, lo=1, hi=1024, doc="copies of the parallel env (SuperSuit concat_vec_envs)")


@dataclass(frozen=True)
class ReferenceConfig:
    """The non-learning optimisation reference (``marl_mec.algos.reference``): grid sizes of its per-slot search."""

    gamma_points: int = param(241, lo=3, hi=100_000, doc="compression ratios searched per user, on [gamma_min, 1]")
    cpu_units: int = param(
        120, lo=2, hi=10_000, doc="units the UAV CPU is split in (exact allocation by dynamic programming)"
    )
    move_points: int = param(7, lo=2, hi=51, doc="candidate displacements per axis within the robust speed radius")


@dataclass(frozen=True)
class BenchmarlConfig:
    """The BenchMARL learners (``benchmarl-mappo``, ``benchmarl-masac``, ...; ``marl_mec.algos.benchmarl``): the
    settings of BenchMARL's ``ExperimentConfig`` and MLP model that a run sets, at BenchMARL's defaults (each
    algorithm's own settings are BenchMARL's defaults too). One batch of ``frames_per_batch`` environment steps is
    collected from ``n_envs`` scenarios, then trained on; the budget ``run.total_steps`` is a whole number of
    batches."""

    frames_per_batch: int = param(
        4000,
        lo=1,
        doc="environment steps collected per iteration (on- and off-policy); BenchMARL's default is 6000",
        source="[decision] a divisor of every profile's budget",
    )
    n_envs: int = param(10, lo=1, hi=1024, doc="scenarios collected together (n_envs_per_worker)", source="BenchMARL")
    lr: float = param(5e-5, lo=0, lo_open=True, doc="Adam learning rate", source="BenchMARL")
    gamma: float = param(0.99, lo=0, hi=1, doc="discount factor", source="BenchMARL")
    on_policy_minibatch_size: int = param(400, lo=1, doc="on-policy minibatch (frames)", source="BenchMARL")
    on_policy_n_minibatch_iters: int = param(45, lo=1, doc="on-policy minibatches per iteration", source="BenchMARL")
    off_policy_n_optimizer_steps: int = param(1000, lo=1, doc="off-policy updates per iteration", source="BenchMARL")
    off_policy_train_batch_size: int = param(128, lo=1, doc="off-policy minibatch (frames)", source="BenchMARL")
    off_policy_memory_size: int = param(1_000_000, lo=1, doc="replay capacity (frames)", source="BenchMARL")
    off_policy_init_random_frames: int = param(0, lo=0, doc="uniform-random frames first", source="BenchMARL")
    hidden_sizes: int = param(256, lo=1, hi=4096, doc="units per hidden layer (MLP, tanh)", source="BenchMARL")
    num_hidden_layers: int = param(2, lo=1, hi=8, doc="hidden layers", source="BenchMARL")
    share_policy_params: bool = param(True, doc="one policy per agent group (uav, user)", source="BenchMARL")
