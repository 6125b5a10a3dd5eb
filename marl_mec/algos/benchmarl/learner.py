"""A BenchMARL algorithm trained on the task family into a run directory of this project's shape.

BenchMARL owns its loop (collection, replay, its algorithm's update); a BenchMARL ``Callback`` reports into the run
directory: TensorBoard at environment steps (training episodes' returns, the groups' losses), ``eval.csv`` from this
project's evaluator on the shared evaluation seeds every ``run.eval_every`` steps (at the end of the iteration that
crosses it), ``summary.json`` and ``actor.pt`` (the policy's state dict, weights-only). BenchMARL's own loggers,
evaluation, JSON and checkpoints are off: its checkpoints and ``config.pkl`` are pickles, and loading a pickle runs
code. Its experiment folder is a temporary directory, removed at the end.

A run is not resumable (like the SB3 learners'): an interrupted one starts again. Same seed, same numbers.
"""

from __future__ import annotations

import functools
import tempfile
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import benchmarl
import benchmarl.algorithms
import numpy as np
import torch
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.experiment.callback import Callback
from benchmarl.models.mlp import MlpConfig
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from marl_mec.algos.base import Reporter, RunClock, params_checksum
from marl_mec.algos.benchmarl.task import MarlMecTaskClass
from marl_mec.algos.precision import resolve_device
from marl_mec.config import Config, ConfigError, config_from_dict, config_to_dict
from marl_mec.envs.core import group_action_positions, group_observations

# ``--algo benchmarl-<name>``: BenchMARL's algorithm config class; all of them act in continuous spaces.
ALGORITHMS = {
    "mappo": "MappoConfig",
    "ippo": "IppoConfig",
    "masac": "MasacConfig",
    "isac": "IsacConfig",
    "maddpg": "MaddpgConfig",
    "iddpg": "IddpgConfig",
}
PREFIX = "benchmarl-"

# Deprecation notices TorchRL 0.11 gives BenchMARL 1.5 itself (its collector class, its weight updaters), silenced
# while an experiment is built: they are about BenchMARL's code, not this task's.
_LIBRARY_WARNINGS = (r"SyncDataCollector has been deprecated", r"Creating .*WeightUpdater")


@contextmanager
def _progress(show: bool) -> Iterator[None]:
    """BenchMARL's own progress bar (its loop's ``tqdm``, which no setting of its own turns off) shown or not with
    ``run.progress``, as every other learner's is."""
    import benchmarl.experiment.experiment as loop

    bar = loop.tqdm
    if not show:
        loop.tqdm = functools.partial(bar, disable=True)
    try:
        yield
    finally:
        loop.tqdm = bar


@contextmanager
def _quiet() -> Iterator[None]:
    with warnings.catch_warnings():
        for message in _LIBRARY_WARNINGS:
            warnings.filterwarnings("ignore", message=message)
        yield


def algorithm_name(algo: str) -> str:
    """``benchmarl-masac`` -> ``masac``."""
    return algo.removeprefix(PREFIX)


def check_settings(cfg: Config) -> None:
    """The run's settings a BenchMARL learner can run with, or a ``ConfigError`` naming the field and its range."""
    run, hp = cfg.run, cfg.run.benchmarl
    if algorithm_name(run.algo) not in ALGORITHMS:
        raise ConfigError(f"run.algo: {run.algo!r} is not one of {[PREFIX + a for a in ALGORITHMS]}")
    if run.env != "marl_mec":
        raise ConfigError(
            f"run.env: {run.env!r}; BenchMARL learners train on the marl_mec env only (allowed: marl_mec)"
        )
    if run.time_budget_s:
        raise ConfigError(
            f"run.time_budget_s: {run.time_budget_s}; BenchMARL's loop runs its iterations to the end, so a BenchMARL "
            "learner's budget is run.total_steps alone (allowed [0, 0])"
        )
    if run.num_envs != 1:
        raise ConfigError(
            f"run.num_envs: {run.num_envs}; BenchMARL collects run.benchmarl.n_envs scenarios itself, so leave "
            "run.num_envs at 1 (allowed [1, 1]) and set run.benchmarl.n_envs"
        )
    if hp.frames_per_batch % hp.n_envs:
        raise ConfigError(
            f"run.benchmarl.frames_per_batch: {hp.frames_per_batch} is not a multiple of run.benchmarl.n_envs = "
            f"{hp.n_envs} (each iteration collects the same number of steps from every scenario)"
        )
    if run.total_steps % hp.frames_per_batch:
        fits = [f for f in (1000, 2000, 4000, 5000) if run.total_steps % f == 0 and f % hp.n_envs == 0]
        raise ConfigError(
            f"run.total_steps: {run.total_steps} is not a whole number of run.benchmarl.frames_per_batch = "
            f"{hp.frames_per_batch} batches (the budget is environment steps, exactly); allowed: multiples of "
            f"{hp.frames_per_batch}" + (f", or set frames_per_batch to one of {fits}" if fits else "")
        )


def experiment_config(cfg: Config, save_folder: str | Path) -> ExperimentConfig:
    """BenchMARL's default ``ExperimentConfig`` with the run's budget, device and ``run.benchmarl`` settings, its own
    loggers, evaluation, JSON, rendering and checkpoints off (this project's recorder and evaluator report)."""
    hp, run = cfg.run.benchmarl, cfg.run
    ec = ExperimentConfig.get_from_yaml()
    device = str(resolve_device(run.device))
    ec.sampling_device = ec.train_device = ec.buffer_device = device
    ec.share_policy_params = hp.share_policy_params
    ec.gamma, ec.lr = hp.gamma, hp.lr
    ec.max_n_frames, ec.max_n_iters = run.total_steps, None
    ec.on_policy_collected_frames_per_batch = ec.off_policy_collected_frames_per_batch = hp.frames_per_batch
    ec.on_policy_n_envs_per_worker = ec.off_policy_n_envs_per_worker = hp.n_envs
    ec.on_policy_minibatch_size = hp.on_policy_minibatch_size
    ec.on_policy_n_minibatch_iters = hp.on_policy_n_minibatch_iters
    ec.off_policy_n_optimizer_steps = hp.off_policy_n_optimizer_steps
    ec.off_policy_train_batch_size = hp.off_policy_train_batch_size
    ec.off_policy_memory_size = hp.off_policy_memory_size
    ec.off_policy_init_random_frames = hp.off_policy_init_random_frames
    ec.loggers, ec.create_json, ec.evaluation, ec.render = [], False, False, False
    ec.checkpoint_interval, ec.checkpoint_at_end = 0, False
    ec.save_folder = str(save_folder)
    return ec


def build_experiment(cfg: Config, save_folder: str | Path, callbacks: Sequence[Callback] = ()) -> Experiment:
    """The BenchMARL experiment of the run: the task of its scenario, the algorithm at BenchMARL's defaults, an MLP
    of ``run.benchmarl``'s sizes (BenchMARL's tanh MLP), seeded with ``run.seed``."""
    check_settings(cfg)
    hp = cfg.run.benchmarl
    algo_cls = getattr(benchmarl.algorithms, ALGORITHMS[algorithm_name(cfg.run.algo)])
    model = MlpConfig.get_from_yaml()
    model.num_cells = [hp.hidden_sizes] * hp.num_hidden_layers
    task = MarlMecTaskClass("run", config_to_dict(cfg.scenario))
    with _quiet():
        return Experiment(
            task=task,
            algorithm_config=algo_cls.get_from_yaml(),
            model_config=model,
            seed=cfg.run.seed,
            config=experiment_config(cfg, save_folder),
            callbacks=list(callbacks),
        )


class BenchmarlPolicy:
    """A BenchMARL policy acting on the joint observation (``observation="agents"``): each group's agents'
    observations cut from it, the policy run on them (deterministic: the distribution's mode), each group's actions
    placed in the flat joint action in [-1, 1].

    :param policy: the experiment's policy (a ``TensorDictSequential`` over the groups).
    :param layout: the env's ``agent_layout()``.
    """

    def __init__(self, policy: Any, layout: dict[str, Any]) -> None:
        self.policy, self.groups = policy, layout["groups"]
        self.act_dim = sum(g["n_agents"] * g["act_dim"] for g in self.groups.values())

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        joint = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        single = joint.ndim == 1
        joint = joint[None] if single else joint
        B = joint.shape[0]
        td = TensorDict(
            {
                name: TensorDict({"observation": group_observations(joint, g)}, batch_size=[B, g["n_agents"]])
                for name, g in self.groups.items()
            },
            batch_size=[B],
        )
        mode = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
        with torch.no_grad(), set_exploration_type(mode):
            out = self.policy(td)
        flat = np.empty((B, self.act_dim))
        for name, g in self.groups.items():
            acts = out[name, "action"].reshape(B, g["n_agents"] * g["act_dim"]).double().numpy()
            flat[:, group_action_positions(g)] = acts
        return flat[0] if single else flat


class Report(Callback):  # type: ignore[misc]
    """BenchMARL's iterations into the run directory, at environment steps: training episodes' returns, the groups'
    losses, and this project's evaluation at the end of each iteration that crosses ``run.eval_every``."""

    def __init__(
        self,
        run: Any,
        rec: Reporter,
        make_env: Callable[[], Any],
        layout: dict[str, Any],
        rows: list[dict[str, float]],
        state: dict[str, Any],
        clock: RunClock,
    ) -> None:
        super().__init__()
        self.run = run
        self.rec, self.make_env, self.layout, self.rows, self.state, self.clock = (
            rec,
            make_env,
            layout,
            rows,
            state,
            clock,
        )

    def __getstate__(self) -> dict[str, Any]:
        return {}  # BenchMARL pickles its callbacks into config.pkl, which this project never loads

    def on_batch_collected(self, batch: Any) -> None:
        done = batch["next", "done"].reshape(-1)
        group = next(iter(self.experiment.group_map))  # the reward is shared: any agent's return is the return
        returns = batch["next", group, "episode_reward"][..., 0, 0].reshape(-1)[done]
        self.state["episodes"] += int(done.sum())
        self.rec.episodes(returns.tolist(), [], self.experiment.total_frames)

    def on_train_end(self, training_td: Any, group: str) -> None:
        run, step = self.run, self.experiment.total_frames
        self.rec.stats(
            {
                f"losses/{group}_{k}": v.float().mean().item()
                for k, v in training_td.items()
                if isinstance(v, torch.Tensor) and v.is_floating_point()
            },
            step,
        )
        if group != list(self.experiment.train_group_map)[-1]:
            return
        last = self.state["last_eval"]
        if step // run.eval_every != last // run.eval_every or step >= run.total_steps:
            self.state["last_eval"] = step
            policy = BenchmarlPolicy(self.experiment.policy, self.layout)
            self.rec.evaluate(policy, self.make_env, self.rows, step, self.clock.times())


def policy_weights(policy: Any) -> dict[str, torch.Tensor]:
    """The policy's tensors: its state dict less the metadata TensorDict parameters keep beside them (their batch
    size and device), which a fresh policy of the same config holds already."""
    return {k: v for k, v in policy.state_dict().items() if isinstance(v, torch.Tensor)}


def train_benchmarl(cfg: Config, open_reporter: Callable[[], Reporter], make_env: Callable[[], Any]) -> dict[str, Any]:
    """Train ``benchmarl-<algorithm>`` for ``run.total_steps`` environment steps into the run directory that
    ``open_reporter`` opens, evaluating every ``run.eval_every`` on ``make_env()`` (the joint observation)."""
    check_settings(cfg)
    run = cfg.run
    if run.threads:
        torch.set_num_threads(run.threads)
    eval_env = make_env()
    layout = eval_env.unwrapped.agent_layout()
    obs_dim, act_dim = int(eval_env.observation_space.shape[0]), int(eval_env.action_space.shape[0])
    eval_env.close()
    rows: list[dict[str, float]] = []
    state = {"episodes": 0, "last_eval": 0}
    clock = RunClock(run)
    rec = open_reporter()

    try:
        with tempfile.TemporaryDirectory(prefix="marl_mec_benchmarl_") as folder:
            experiment = build_experiment(cfg, folder, [Report(run, rec, make_env, layout, rows, state, clock)])
            with _progress(run.progress):
                experiment.run()
    finally:
        rec.close()
    rec.export(
        {
            "actor": policy_weights(experiment.policy),
            "obs_dim": obs_dim,
            "act_dim": act_dim,
            "kind": "benchmarl",
            "algorithm": algorithm_name(run.algo),
        }
    )
    return rec.summary(
        {
            "steps": experiment.total_frames,
            "iterations": experiment.n_iters_performed,
            "train_episodes": state["episodes"],
            **clock.times(),
            "threads": torch.get_num_threads(),
            "device": str(resolve_device(run.device)),
            "actor_checksum": params_checksum(policy_weights(experiment.policy)),
            "benchmarl_version": benchmarl.__version__,
        },
        rows,
    )


def benchmarl_policy_from_export(saved: dict[str, Any], env: Any) -> BenchmarlPolicy:
    """Rebuild the policy of ``actor.pt`` (weights-only: the state dict, the run's config as plain data): the
    experiment of that config is built (nothing trained) and the weights loaded into its policy."""
    cfg = config_from_dict(saved["config"])
    layout = env.unwrapped.agent_layout()
    with tempfile.TemporaryDirectory(prefix="marl_mec_benchmarl_") as folder:
        experiment = build_experiment(cfg, folder)
        state = experiment.policy.state_dict()
        unknown = sorted(set(saved["actor"]) - set(state))
        if unknown:
            raise ValueError(f"the policy file's weights {unknown[:3]} are not the policy's of this config")
        experiment.policy.load_state_dict(state | saved["actor"])
        experiment.close()
    return BenchmarlPolicy(experiment.policy, layout)
