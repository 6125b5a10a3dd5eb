"""Stable-Baselines3 learners on the shared recorder and evaluator: SB3 owns its rollout loop, a callback reports
into the run directory (TensorBoard at environment steps, ``eval.csv`` on the shared evaluation seeds,
``summary.json``), and the exported policy is weights-only (the SB3 policy's state dict and its sizes).

``ippo``: one PPO policy shared by every agent of the parallel env through SuperSuit (padded observations and
actions, a one-hot agent indicator, ``pettingzoo_env_to_vec_env_v1``, ``concat_vec_envs_v1``). SuperSuit's vector
env has agents x copies entries, so SB3's timesteps are agent-steps; every budget here is environment steps.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces

from marl_mec.config import Config, ConfigError
from marl_mec.experiments.train import Recorder, make_env, params_checksum, resolve_device


def unit_box_actions(env: Any) -> Any:
    """The parallel env with every agent acting in [-1, 1], mapped affinely onto its [0, 1] actions.

    SB3's Gaussian policies start at mean 0 with std 1 and clip to the action box; on [0, 1] half of every
    component would sit at 0 from the start (no compression budget, no CPU weight), a policy far worse than
    uniform random. On [-1, 1] the initial policy is centred in the box, as SB3's docs recommend.
    """
    from pettingzoo.utils.wrappers import BaseParallelWrapper

    class UnitBoxActions(BaseParallelWrapper):  # type: ignore[misc]
        def action_space(self, agent: str) -> spaces.Box:
            inner = self.env.action_space(agent)
            return spaces.Box(-1.0, 1.0, inner.shape, inner.dtype)

        def step(self, actions: dict[str, Any]) -> Any:
            return self.env.step({a: (np.asarray(v, dtype=np.float64) + 1.0) / 2.0 for a, v in actions.items()})

    return UnitBoxActions(env)


def ippo_vec_env(cfg: Config, copies: int) -> tuple[Any, Any]:
    """(SB3 vector env, SuperSuit's ConcatVecEnv under it) over ``copies`` parallel envs of the scenario."""
    import supersuit as ss

    from marl_mec.envs import MecParallelEnv

    par = unit_box_actions(MecParallelEnv(cfg.scenario))
    par = ss.agent_indicator_v0(ss.pad_action_space_v0(ss.pad_observations_v0(par)))
    sb3_vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(par), copies, num_cpus=0, base_class="stable_baselines3")
    return sb3_vec, sb3_vec.venv


def _policy_kwargs(hidden: int, layers: int) -> dict[str, Any]:
    return {"net_arch": [hidden] * layers, "activation_fn": torch.nn.ReLU}


class SharedAgentPolicy:
    """The shared SB3 policy acting for every agent on the joint observation (``observation="agents"``), each
    agent on its own observation padded and tagged exactly as SuperSuit does (zeros to the widest observation,
    then a one-hot agent index); the agents' padded actions in [-1, 1] are cut to size, mapped onto [0, 1]
    (``unit_box_actions``) and placed in the flat joint action.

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
            n, d, off = g["n_agents"], g["obs_dim"], g["obs_offset"]
            out[:, i : i + n, :d] = joint[:, off : off + n * d].reshape(B, n, d)
            i += n
        out[:, :, self.obs_width :] = self._indicator
        return out.reshape(B * self.n_agents, -1)

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        joint = np.asarray(obs, dtype=np.float64)
        single = joint.ndim == 1
        joint = joint[None] if single else joint
        B = joint.shape[0]
        acts, _ = self.policy.predict(self.agent_observations(joint), deterministic=deterministic)
        acts = (np.clip(acts.reshape(B, self.n_agents, self.act_width), -1.0, 1.0) + 1.0) / 2.0  # as unit_box_actions
        flat = np.empty((B, self.act_dim))
        i = 0
        for g in self.layout["groups"].values():
            n, a = g["n_agents"], g["act_dim"]
            flat[:, np.asarray(g["act_index"]).ravel()] = acts[:, i : i + n, :a].reshape(B, n * a)
            i += n
        return flat[0] if single else flat


def ippo_policy_from_export(saved: dict[str, Any], layout: dict[str, Any]) -> SharedAgentPolicy:
    """Rebuild the shared policy from ``actor.pt`` (weights-only: state dict, spaces' sizes, network sizes)."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    obs_space = spaces.Box(0.0, 1.0, (saved["obs_width"],), np.float32)
    act_space = spaces.Box(-1.0, 1.0, (saved["act_width"],), np.float32)
    policy = ActorCriticPolicy(obs_space, act_space, lambda _: 0.0, **_policy_kwargs(saved["hidden"], saved["layers"]))
    policy.load_state_dict(saved["actor"])
    policy.set_training_mode(False)
    return SharedAgentPolicy(policy, layout)


def train_sb3(cfg: Config, run_dir: Path) -> dict[str, Any]:
    """Train ``ippo`` for ``run.total_steps`` environment steps, evaluating every ``run.eval_every``."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.utils import set_random_seed
    from tqdm import tqdm

    run, hp = cfg.run, cfg.run.ippo
    if run.num_envs != 1:
        raise ConfigError(f"run.num_envs: {run.num_envs}; ippo collects ippo.copies parallel envs through SuperSuit, "
                          "so leave run.num_envs at 1 (allowed [1, 1]) and set ippo.copies")  # fmt: skip
    if run.env != "marl_mec":
        raise ConfigError(f"run.env: {run.env!r}; ippo trains on the marl_mec parallel env only (allowed: marl_mec)")
    if run.threads:
        torch.set_num_threads(run.threads)
    device = resolve_device(run.device)
    eval_env = make_env(cfg)
    layout = eval_env.unwrapped.agent_layout()
    eval_env.close()
    n_agents = sum(g["n_agents"] for g in layout["groups"].values())
    vec, concat = ippo_vec_env(cfg, hp.copies)
    rec = Recorder(cfg, run_dir)
    rows: list[dict[str, float]] = []
    t0 = time.perf_counter()
    state = {"episodes": 0, "next_eval": run.eval_every, "returns": np.zeros(hp.copies)}
    bar = tqdm(total=run.total_steps, disable=not run.progress, unit="step", dynamic_ncols=True)

    class Report(BaseCallback):  # type: ignore[misc]
        """SB3's steps into the run directory: episodes, losses and evaluations at environment steps."""

        def env_steps(self) -> int:
            return self.num_timesteps // n_agents

        def _on_step(self) -> bool:
            step = self.env_steps()
            infos, rewards = self.locals["infos"], self.locals["rewards"]
            state["returns"] += rewards[::n_agents]  # the shared reward, once per copy
            ended = [c for c in range(hp.copies) if "episode_totals" in infos[c * n_agents]]
            if ended:
                state["episodes"] += len(ended)
                rec.episodes([float(state["returns"][c]) for c in ended],
                             [infos[c * n_agents]["episode_totals"] for c in ended], step)  # fmt: skip
                state["returns"][ended] = 0.0
            done = step >= run.total_steps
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
            policy = SharedAgentPolicy(self.model.policy, layout)
            self.model.policy.set_training_mode(False)
            rec.evaluate(policy, lambda: make_env(cfg), rows, step, time.perf_counter() - t0)

    try:
        # SB3's seed= (and set_random_seed on the model) fails on SuperSuit's vector env: seed the RNGs and the
        # envs' reset instead.
        set_random_seed(run.seed)
        concat.reset(seed=run.seed)
        model = PPO("MlpPolicy", vec, learning_rate=hp.learning_rate, n_steps=hp.n_steps, batch_size=hp.batch_size,
                    n_epochs=hp.n_epochs, gamma=hp.discount, gae_lambda=hp.gae_lambda, clip_range=hp.clip_range,
                    ent_coef=hp.ent_coef, policy_kwargs=_policy_kwargs(hp.hidden_sizes, hp.num_hidden_layers),
                    device=device, verbose=0)  # fmt: skip
        report = Report()
        model.learn(total_timesteps=run.total_steps * n_agents, callback=report, log_interval=None)
    finally:
        bar.close()
        vec.close()
        rec.close()
    obs_width = int(model.observation_space.shape[0])
    rec.export({"actor": model.policy.state_dict(), "obs_width": obs_width, "act_width": int(model.action_space.shape[0]),
                "hidden": hp.hidden_sizes, "layers": hp.num_hidden_layers, "kind": "sb3_shared_agents"})  # fmt: skip
    return rec.summary({
        "steps": report.env_steps(), "agent_steps": model.num_timesteps, "train_episodes": state["episodes"],
        "wall_s": time.perf_counter() - t0, "threads": torch.get_num_threads(), "device": str(device),
        "actor_checksum": params_checksum(model.policy),
    }, rows)  # fmt: skip
