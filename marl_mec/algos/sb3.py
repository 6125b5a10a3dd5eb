"""Stable-Baselines3 learners on the shared recorder and evaluator: SB3 owns its rollout loop, a callback reports
into the run directory (TensorBoard at environment steps, ``eval.csv`` on the shared evaluation seeds,
``summary.json``), and the exported policy is weights-only (the SB3 policy's state dict and its sizes).

``ppo`` / ``a2c``: SB3's PPO and A2C (Gaussian ``MlpPolicy``) on the paper's single-agent MDP, collected from
``copies`` scenarios of the batched core in one numpy call a step (``CoreVecEnv``), acting in [-1, 1].

``ippo``: one PPO policy shared by every agent of the parallel env through SuperSuit (padded observations and
actions, a one-hot agent indicator, ``pettingzoo_env_to_vec_env_v1``, ``concat_vec_envs_v1``). SuperSuit's vector
env has agents x copies entries, so SB3's timesteps are agent-steps; every budget here is environment steps.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv

from marl_mec.algos.base import (
    Checkpoints,
    Reporter,
    RunClock,
    TrainingInterrupted,
    defer_interrupts,
    params_checksum,
    restore_interrupts,
)
from marl_mec.algos.precision import resolve_device
from marl_mec.config import Config, ConfigError
from marl_mec.envs.actions import action_box, observation_box
from marl_mec.envs.core import group_action_positions, group_observations


class CoreVecEnv(VecEnv):  # type: ignore[misc]
    """An SB3 ``VecEnv`` over ``copies`` scenarios of the batched core (``MecVectorEnv``, the paper's state): one
    numpy call steps them all, in the envs' own spaces (float32; actions in [-1, 1]).
    SB3's same-step autoreset: when the episodes end (they run in lockstep, truncated after N slots), each info
    holds ``terminal_observation``, ``TimeLimit.truncated`` (so SB3 bootstraps the value) and ``episode_totals``,
    and the returned observations are the next episodes' first.

    :param cfg: the run's config (its scenario).
    :param copies: B, the scenarios stepped together.
    """

    def __init__(self, cfg: Config, copies: int) -> None:
        from marl_mec.envs import MecVectorEnv

        self.env = MecVectorEnv(copies, cfg.scenario, observation="state")
        super().__init__(copies, self.env.single_observation_space, self.env.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        seeds = None if any(s is None for s in self._seeds) else list(self._seeds)
        obs, _ = self.env.reset(seed=seeds)
        self._reset_seeds()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        assert self._actions is not None, "step_async first"
        obs, reward, terminated, truncated, infos = self.env.step(self._actions)
        done = terminated | truncated
        out: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done.any():
            totals = infos["episode_totals"]
            for b in np.flatnonzero(done):
                out[b] = {
                    "terminal_observation": obs[b],
                    "TimeLimit.truncated": bool(truncated[b]),
                    "episode_totals": {k: float(v[b]) for k, v in totals.items()},
                }
            obs, _ = self.env.reset()
        return obs, reward.astype(np.float32), done, out

    def close(self) -> None:
        self.env.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        if attr_name == "render_mode":
            return [None] * len(self._indices(indices))
        return [getattr(self.env, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        raise AttributeError(f"CoreVecEnv: the {self.num_envs} scenarios share one core; set_attr is not supported")

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        raise AttributeError(f"CoreVecEnv: the scenarios share one core; call {method_name} on .env")

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _indices(self, indices: Any) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [indices] if isinstance(indices, int) else list(indices)


class StatePolicy:
    """An SB3 policy acting on the paper's state, in the env's [-1, 1] actions."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        a, _ = self.policy.predict(np.asarray(obs, dtype=np.float32), deterministic=deterministic)
        return np.asarray(a, dtype=np.float64)


def sb3_policy_from_export(saved: dict[str, Any], env: Any) -> StatePolicy:
    """Rebuild a ``ppo``/``a2c`` policy from ``actor.pt`` (weights-only: state dict and sizes) for ``env``."""
    if env.observation_space.shape != (saved["obs_dim"],) or env.action_space.shape != (saved["act_dim"],):
        raise ValueError(
            f"the env's spaces are {env.observation_space.shape}/{env.action_space.shape}; the policy was "
            f"trained on ({saved['obs_dim']},)/({saved['act_dim']},)"
        )
    return StatePolicy(_rebuild_policy(saved, saved["obs_dim"], saved["act_dim"]))


def _rebuild_policy(saved: dict[str, Any], obs_dim: int, act_dim: int) -> Any:
    from stable_baselines3.common.policies import ActorCriticPolicy

    policy = ActorCriticPolicy(
        observation_box(obs_dim),
        action_box((act_dim,)),
        lambda _: 0.0,
        **_policy_kwargs(saved["hidden"], saved["layers"]),
    )
    policy.load_state_dict(saved["actor"])
    policy.set_training_mode(False)
    return policy


def ippo_vec_env(cfg: Config, copies: int) -> tuple[Any, Any]:
    """(SB3 vector env, SuperSuit's ConcatVecEnv under it) over ``copies`` parallel envs of the scenario."""
    import supersuit as ss

    from marl_mec.envs import MecParallelEnv

    par = ss.agent_indicator_v0(ss.pad_action_space_v0(ss.pad_observations_v0(MecParallelEnv(cfg.scenario))))
    sb3_vec = ss.concat_vec_envs_v1(
        ss.pettingzoo_env_to_vec_env_v1(par), copies, num_cpus=0, base_class="stable_baselines3"
    )
    return sb3_vec, sb3_vec.venv


def _policy_kwargs(hidden: int, layers: int) -> dict[str, Any]:
    return {"net_arch": [hidden] * layers, "activation_fn": torch.nn.ReLU}


class SharedAgentPolicy:
    """The shared SB3 policy acting for every agent on the joint observation (``observation="agents"``), each
    agent on its own observation padded and tagged exactly as SuperSuit does (zeros to the widest observation,
    then a one-hot agent index); the agents' padded actions in [-1, 1] are cut to size and placed in the flat
    joint action.

    :param policy: an SB3 ``ActorCriticPolicy`` (its ``predict`` acts).
    :param layout: the env's ``agent_layout()``.
    """

    def __init__(self, policy: Any, layout: dict[str, Any]) -> None:
        self.policy, self.layout = policy, layout
        groups = list(layout["groups"].values())
        self.n_agents = sum(g["n_agents"] for g in groups)
        self.obs_width = max(g["obs_dim"] for g in groups)
        self.act_width = max(g["act_dim"] for g in groups)
        self.act_dim = sum(g["n_agents"] * g["act_dim"] for g in groups)
        self._indicator = np.eye(self.n_agents, dtype=np.float32)

    def agent_observations(self, joint: np.ndarray) -> np.ndarray:
        """(B, D) joint observations -> (B * agents, padded width + agents), in ``possible_agents`` order."""
        B = joint.shape[0]
        out = np.zeros((B, self.n_agents, self.obs_width + self.n_agents), dtype=np.float32)
        i = 0
        for g in self.layout["groups"].values():
            n = g["n_agents"]
            out[:, i : i + n, : g["obs_dim"]] = group_observations(joint, g)
            i += n
        out[:, :, self.obs_width :] = self._indicator
        return out.reshape(B * self.n_agents, -1)

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        joint = np.asarray(obs, dtype=np.float64)
        single = joint.ndim == 1
        joint = joint[None] if single else joint
        B = joint.shape[0]
        acts, _ = self.policy.predict(self.agent_observations(joint), deterministic=deterministic)
        acts = acts.reshape(B, self.n_agents, self.act_width)
        flat = np.empty((B, self.act_dim))
        i = 0
        for g in self.layout["groups"].values():
            n, a = g["n_agents"], g["act_dim"]
            flat[:, group_action_positions(g)] = acts[:, i : i + n, :a].reshape(B, n * a)
            i += n
        return flat[0] if single else flat


def ippo_policy_from_export(saved: dict[str, Any], layout: dict[str, Any]) -> SharedAgentPolicy:
    """Rebuild the shared policy from ``actor.pt`` (weights-only: state dict, spaces' sizes, network sizes)."""
    return SharedAgentPolicy(_rebuild_policy(saved, saved["obs_width"], saved["act_width"]), layout)


def train_sb3(
    cfg: Config, open_reporter: Callable[[], Reporter], make_env: Callable[[], Any], checkpoints: Checkpoints
) -> dict[str, Any]:
    """Train ``ippo``, ``ppo`` or ``a2c`` for ``run.total_steps`` environment steps into the run directory that
    ``open_reporter`` opens, evaluating every ``run.eval_every`` on ``make_env()``.

    Checkpoints (``checkpoints``) are taken where SB3 starts a rollout, the first after every ``run.checkpoint_every``
    environment steps, and where a SIGINT/SIGTERM is answered (at the next rollout's start: ``TrainingInterrupted``):
    there SB3's state is its networks, optimiser, counters, last observations and the global RNGs, with the envs'
    states, so a resumed run (``checkpoints.resumed``) goes on bit for bit."""
    from stable_baselines3 import A2C, PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.utils import set_random_seed
    from tqdm import tqdm

    run = cfg.run
    algo = run.algo
    hp = getattr(run, algo)
    if run.num_envs != 1:
        raise ConfigError(
            f"run.num_envs: {run.num_envs}; {algo} collects {algo}.copies scenarios in its own vector "
            f"env, so leave run.num_envs at 1 (allowed [1, 1]) and set {algo}.copies"
        )
    if run.env != "marl_mec":
        raise ConfigError(f"run.env: {run.env!r}; {algo} trains on the marl_mec env only (allowed: marl_mec)")
    if run.threads:
        torch.set_num_threads(run.threads)
    device = resolve_device(run.device)
    if algo == "ippo":
        eval_env = make_env()
        layout = eval_env.unwrapped.agent_layout()
        eval_env.close()
        stride = sum(g["n_agents"] for g in layout["groups"].values())  # SuperSuit: one entry per agent and copy
        vec, seeded = ippo_vec_env(cfg, hp.copies)
        cores = [v.par_env.unwrapped for v in seeded.vec_envs]  # the parallel envs SuperSuit steps, one per copy
        as_policy: Any = lambda p: SharedAgentPolicy(p, layout)  # noqa: E731
    else:
        stride = 1
        vec = seeded = CoreVecEnv(cfg, hp.copies)
        cores = [vec.env]
        as_policy = StatePolicy
    common = dict(
        learning_rate=hp.learning_rate,
        n_steps=hp.n_steps,
        gamma=hp.discount,
        gae_lambda=hp.gae_lambda,
        ent_coef=hp.ent_coef,
        policy_kwargs=_policy_kwargs(hp.hidden_sizes, hp.num_hidden_layers),
        device=device,
        verbose=0,
    )
    # SB3's seed= (and set_random_seed on the model) fails on SuperSuit's vector env: seed the RNGs and the envs'
    # reset instead (the same for every SB3 learner here).
    set_random_seed(run.seed)
    if algo == "ippo":
        seeded.reset(seed=run.seed)
    else:
        seeded.seed(run.seed)
    model: A2C | PPO
    if algo == "a2c":
        model = A2C("MlpPolicy", vec, **common)
    else:
        model = PPO(
            "MlpPolicy", vec, batch_size=hp.batch_size, n_epochs=hp.n_epochs, clip_range=hp.clip_range, **common
        )
    state: dict[str, Any] = {
        "episodes": 0,
        "next_eval": run.eval_every,
        "next_checkpoint": run.checkpoint_every,
        "returns": np.zeros(hp.copies),
        "out_of_time": False,
    }
    rows: list[dict[str, float]] = []
    times = {"wall_s": 0.0, "cpu_s": 0.0}
    if checkpoints.resumed is not None:
        try:
            loop = _restore(model, cores, checkpoints.resumed)
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            vec.close()
            raise checkpoints.unfit(f"{type(exc).__name__}: {exc}") from None
        state |= loop["state"]
        rows, times = loop["rows"], loop["times"]
    rec = open_reporter()
    clock = RunClock(run, times["wall_s"], times["cpu_s"])
    bar = tqdm(
        total=run.total_steps,
        initial=model.num_timesteps // stride,
        disable=not run.progress,
        unit="step",
        dynamic_ncols=True,
    )
    received: list[int] = []  # a signal to answer at the next rollout's start

    class Report(BaseCallback):  # type: ignore[misc]
        """SB3's steps into the run directory: episodes, losses and evaluations at environment steps; checkpoints
        where a rollout starts."""

        def env_steps(self) -> int:
            return self.num_timesteps // stride

        def _on_rollout_start(self) -> None:
            step = self.env_steps()
            if not received and step < state["next_checkpoint"]:
                return
            state["next_checkpoint"] = (step // run.checkpoint_every + 1) * run.checkpoint_every
            loop = {"state": state, "rows": rows, "times": clock.times()}
            path = checkpoints.save(_snapshot(self.model, cores, loop), step)
            if received:
                raise TrainingInterrupted(received[0], step, path)

        def _on_step(self) -> bool:
            step = self.env_steps()
            infos, rewards = self.locals["infos"], self.locals["rewards"]
            state["returns"] += rewards[::stride]  # the shared reward, once per copy
            ended = [c for c in range(hp.copies) if "episode_totals" in infos[c * stride]]
            if ended:
                state["episodes"] += len(ended)
                rec.episodes(
                    [float(state["returns"][c]) for c in ended],
                    [infos[c * stride]["episode_totals"] for c in ended],
                    step,
                )
                state["returns"][ended] = 0.0
            state["out_of_time"] = clock.out_of_time()
            done = step >= run.total_steps or state["out_of_time"]
            if step >= state["next_eval"] or done:
                state["next_eval"] = (step // run.eval_every + 1) * run.eval_every
                self.evaluate(step)
            bar.n = min(step, run.total_steps)
            bar.refresh()
            return not done  # the budget is environment steps: stop mid-rollout rather than finish SB3's rollout

        def _on_rollout_end(self) -> None:
            values = self.model.logger.name_to_value  # the last update's statistics (never dumped: see learn)
            rec.stats({f"losses/{k[6:]}": v for k, v in values.items() if k.startswith("train/")}, self.env_steps())

        def evaluate(self, step: int) -> None:
            self.model.policy.set_training_mode(False)
            rec.evaluate(as_policy(self.model.policy), make_env, rows, step, clock.times())

    handlers = defer_interrupts(received.append)
    try:
        report = Report()
        left = run.total_steps * stride - model.num_timesteps
        model.learn(
            total_timesteps=left,
            callback=report,
            log_interval=None,  # type: ignore[arg-type]
            reset_num_timesteps=checkpoints.resumed is None,
        )
    finally:
        restore_interrupts(handlers)
        bar.close()
        vec.close()
        rec.close()
    obs_width, act_width = spaces.flatdim(model.observation_space), spaces.flatdim(model.action_space)  # flat boxes
    sizes = {"hidden": hp.hidden_sizes, "layers": hp.num_hidden_layers}
    if algo == "ippo":
        rec.export(
            {
                "actor": model.policy.state_dict(),
                "obs_width": obs_width,
                "act_width": act_width,
                **sizes,
                "kind": "sb3_shared_agents",
            }
        )
    else:
        rec.export(
            {
                "actor": model.policy.state_dict(),
                "obs_dim": obs_width,
                "act_dim": act_width,
                **sizes,
                "kind": "sb3_single_agent",
                "algo": algo,
            }
        )
    return rec.summary(
        {
            "steps": report.env_steps(),
            "agent_steps": model.num_timesteps,
            "train_episodes": state["episodes"],
            **clock.times(),
            "time_budget_s": run.time_budget_s,
            "time_clock": run.time_clock,
            "out_of_time": state["out_of_time"],
            "threads": torch.get_num_threads(),
            "device": str(device),
            "actor_checksum": params_checksum(model.policy),
        },
        rows,
    )


def _snapshot(model: Any, cores: list[Any], loop: dict[str, Any]) -> dict[str, Any]:
    """SB3's state where a rollout starts (its buffer empty, the last update done), with the envs' and the loop's:
    tensors and plain data, numpy arrays under ``"arrays"`` (``Checkpoints``)."""
    return {
        "policy": model.policy.state_dict(),
        "optimizer": model.policy.optimizer.state_dict(),
        "torch_rng": torch.get_rng_state(),
        "python_rng": random.getstate(),
        "arrays": {
            "numpy_rng": np.random.get_state(legacy=False),  # SB3's minibatches draw from numpy's global generator
            "num_timesteps": int(model.num_timesteps),
            "n_updates": int(model._n_updates),
            "episode_num": int(model._episode_num),
            "last_obs": np.array(model._last_obs, copy=True),
            "last_episode_starts": np.array(model._last_episode_starts, copy=True),
            "envs": [c.state_dict() for c in cores],
            "loop": loop,
        },
    }


def _restore(model: Any, cores: list[Any], saved: dict[str, Any]) -> dict[str, Any]:
    """Put ``_snapshot``'s state back into a new model and its envs; returns the loop's part."""
    arrays = saved["arrays"]
    if len(arrays["envs"]) != len(cores):
        raise ValueError(f"{len(arrays['envs'])} env states for {len(cores)} envs")
    expected = (model.n_envs, *model.observation_space.shape)
    if np.shape(arrays["last_obs"]) != expected:
        raise ValueError(f"observations of shape {np.shape(arrays['last_obs'])}, not {expected}")
    for core, env_state in zip(cores, arrays["envs"], strict=True):
        core.load_state_dict(env_state)
    model.policy.load_state_dict(saved["policy"])
    model.policy.optimizer.load_state_dict(saved["optimizer"])
    model.num_timesteps = int(arrays["num_timesteps"])
    model._n_updates, model._episode_num = int(arrays["n_updates"]), int(arrays["episode_num"])
    model._last_obs = np.asarray(arrays["last_obs"], dtype=np.float32)
    model._last_episode_starts = np.asarray(arrays["last_episode_starts"], dtype=bool)
    torch.set_rng_state(saved["torch_rng"])
    version, internal, gauss = saved["python_rng"]
    random.setstate((version, tuple(internal), gauss))
    np.random.set_state(arrays["numpy_rng"])
    loop = arrays["loop"]
    loop["state"]["returns"] = np.asarray(loop["state"]["returns"], dtype=np.float64)
    return loop
