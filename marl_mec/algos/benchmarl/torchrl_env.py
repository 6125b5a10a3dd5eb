"""The parallel env as a batched TorchRL env: B scenarios of the batched core stepped in one numpy call, with the
groups, keys and specs TorchRL's ``PettingZooWrapper`` gives one parallel env (``uav`` and ``user`` groups, each
with ``observation``, ``action``, ``reward`` and done flags per agent; the global ``state``; root done flags).

Scenario ``i`` of the batch, seeded ``seed + i``, is the parallel env seeded ``seed + i`` under the wrapper
(tested, step for step). It exists for speed: the wrapper runs one parallel env per Python call, and a batch of
them is a loop of TorchRL calls (about 10 ms an environment step at K = 15, against well under 1 ms here for ten).
All B episodes have N slots and end together, so a reset resets all of them.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase, PettingZooWrapper

from marl_mec.config import ScenarioConfig
from marl_mec.envs import MecVectorEnv, parallel_env
from marl_mec.envs.core import group_action_positions, group_observations

# TorchRL's PettingZooWrapper warns that it was tested with one PettingZoo release only; this project tests its
# parallel env under the wrapper with the PettingZoo it installs (tests/test_benchmarl.py), so the warning says
# nothing about this env and is silenced where the wrapper is built, and nowhere else.
_WRAPPER_WARNINGS = (r"PettingZoo in TorchRL is tested using version",)


class MecTorchEnv(EnvBase):  # type: ignore[misc]
    """B scenarios as one TorchRL env of batch size ``[B]``.

    :param scenario: the scenario.
    :param num_envs: B.
    :param seed: the first scenario's seed (``set_seed`` changes it; scenario ``i`` is seeded ``seed + i``).
    :param device: the tensors' device.
    """

    batch_locked = True

    def __init__(self, scenario: ScenarioConfig, num_envs: int, seed: int | None = None, device: Any = "cpu") -> None:
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.venv = MecVectorEnv(num_envs, scenario, observation="agents")
        layout = self.venv.agent_layout()
        self.state_dim, self.groups = layout["state_dim"], layout["groups"]
        self.group_map = {name: [f"{name}_{i}" for i in range(g["n_agents"])] for name, g in self.groups.items()}
        B = num_envs
        f32 = torch.float32

        def per_agent(name: str, entries: dict[str, Any]) -> Composite:
            return Composite(entries, shape=(B, self.groups[name]["n_agents"]))

        def flags(shape: tuple[int, ...]) -> dict[str, Categorical]:
            return {k: Categorical(2, shape, dtype=torch.bool) for k in ("done", "terminated", "truncated")}

        obs = {
            name: per_agent(name, {"observation": Bounded(0.0, 1.0, (B, g["n_agents"], g["obs_dim"]), dtype=f32)})
            for name, g in self.groups.items()
        }
        self.observation_spec = Composite(
            obs | {"state": Bounded(0.0, 1.0, (B, self.state_dim), dtype=f32)}, shape=(B,)
        )
        self.action_spec = Composite(
            {
                name: per_agent(name, {"action": Bounded(-1.0, 1.0, (B, g["n_agents"], g["act_dim"]), dtype=f32)})
                for name, g in self.groups.items()
            },
            shape=(B,),
        )
        self.reward_spec = Composite(
            {
                name: per_agent(name, {"reward": Unbounded((B, g["n_agents"], 1), dtype=f32)})
                for name, g in self.groups.items()
            },
            shape=(B,),
        )
        self.done_spec = Composite(
            flags((B, 1)) | {name: per_agent(name, flags((B, g["n_agents"], 1))) for name, g in self.groups.items()},
            shape=(B,),
        )
        self._seed = seed
        self._act_index = {name: group_action_positions(g) for name, g in self.groups.items()}

    # --------------------------------------------------------------------------------------------- TorchRL
    def _set_seed(self, seed: int | None) -> None:
        self._seed = seed

    def _observation(self, joint: np.ndarray, out: dict[str, Any]) -> TensorDict:
        B = self.batch_size[0]
        t = torch.as_tensor(joint, dtype=torch.float32, device=self.device)
        for name, g in self.groups.items():
            out.setdefault(name, {})["observation"] = group_observations(t, g)
        out["state"] = t[:, : self.state_dim]
        return TensorDict(
            {
                k: TensorDict(v, batch_size=(B, self.groups[k]["n_agents"])) if k in self.groups else v
                for k, v in out.items()
            },
            batch_size=(B,),
            device=self.device,
        )

    def _flags(self, done: bool, out: dict[str, Any]) -> None:
        B = self.batch_size[0]
        for key, value in (("done", done), ("terminated", False), ("truncated", done)):
            out[key] = torch.full((B, 1), value, dtype=torch.bool, device=self.device)
            for name, g in self.groups.items():
                out.setdefault(name, {})[key] = torch.full(
                    (B, g["n_agents"], 1), value, dtype=torch.bool, device=self.device
                )

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDict:
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict["_reset"].reshape(-1)
            if not (bool(mask.all()) or not bool(mask.any())):
                raise RuntimeError("MecTorchEnv: its episodes end together; reset all of them or none")
        seed, self._seed = self._seed, None  # a seed given is used once; later resets continue its generators
        joint, _ = self.venv.reset(seed=seed)
        out: dict[str, Any] = {}
        self._flags(False, out)
        return self._observation(joint, out)

    def _step(self, tensordict: TensorDictBase) -> TensorDict:
        B = self.batch_size[0]
        flat = np.empty((B, self.venv.single_action_space.shape[0]))
        for name in self.groups:
            acts = tensordict[name, "action"].detach().to("cpu", torch.float64).numpy()
            flat[:, self._act_index[name]] = acts.reshape(B, -1)
        joint, reward, _, truncated, _ = self.venv.step(flat)
        out: dict[str, Any] = {}
        r = torch.as_tensor(reward, dtype=torch.float32, device=self.device)
        for name, g in self.groups.items():
            out[name] = {"reward": r[:, None, None].expand(B, g["n_agents"], 1).clone()}
        self._flags(bool(truncated.all()), out)
        return self._observation(joint, out)


def make_torchrl_env(sc: ScenarioConfig, seed: int | None = None, device: Any = "cpu") -> EnvBase:
    """TorchRL's ``PettingZooWrapper`` over the scenario's parallel env, with the state (one env; BenchMARL batches
    several in a ``SerialEnv``)."""
    with warnings.catch_warnings():
        for message in _WRAPPER_WARNINGS:
            warnings.filterwarnings("ignore", message=message)
        return PettingZooWrapper(
            parallel_env(sc), return_state=True, use_mask=False, categorical_actions=True, seed=seed, device=device
        )
