"""The BenchMARL task family ``marl_mec``: the parallel env (every user and every UAV an agent, the shared reward)
as a BenchMARL task. BenchMARL collects from ``MecTorchEnv``, B scenarios of the batched core in one TorchRL env
(the keys and specs of TorchRL's ``PettingZooWrapper`` over the parallel env, 30 times faster than a ``SerialEnv``
of wrappers at K = 15); ``torchrl_env.make_torchrl_env`` gives the wrapper itself, for one env.

- **Groups**: ``uav`` (M agents, each acting the 3-D displacement and the K CPU weights) and ``user`` (K agents, each
  acting its compression ratio and relay share): TorchRL groups the agents by their names' prefix.
- **State**: the paper's MDP state (``ParallelEnv.state()``) under ``"state"``, which BenchMARL's centralised
  critics (MAPPO, MASAC, MADDPG) read; the actors read their own agent's observation.
- **Specs**: float32 observations in [0, 1] and actions in [-1, 1], continuous actions only (QMIX, VDN and IQL,
  discrete-action learners, do not apply).
- **Tasks**: a task's config is a mapping of scenario fields (``marl-mec scenario show`` lists them), the paper's
  values for the rest; the named tasks are the YAML files of ``configs/benchmarl/`` (``paper``, ``users_9``,
  ``uavs_2``), and any mapping makes a task (``MarlMecTaskClass("mine", {"num_users": 20})``).

In a BenchMARL script::

    from marl_mec.algos.benchmarl.task import MarlMecTask
    task = MarlMecTask.PAPER.get_from_yaml()          # configs/benchmarl/paper.yaml
    Experiment(task=task, algorithm_config=MasacConfig.get_from_yaml(), ...).run()
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from benchmarl.environments.common import Task, TaskClass
from torchrl.data import Composite
from torchrl.envs import EnvBase

from marl_mec.algos.benchmarl.torchrl_env import MecTorchEnv
from marl_mec.config import ConfigError, ScenarioConfig, configs_dir, scenario_from, yaml_load

ENV_NAME = "marl_mec"


def tasks_dir() -> Path:
    """Where the named tasks' YAML files live: ``configs/benchmarl/``."""
    return configs_dir("benchmarl")


def task_names() -> list[str]:
    return sorted(p.stem for p in tasks_dir().glob("*.yaml"))


def task_config(task: str | Path) -> dict[str, Any]:
    """A task's config (scenario fields) from its name (``configs/benchmarl/<name>.yaml``) or a YAML path, validated.

    :raises ConfigError: for an unknown task, a file that is no mapping, or a field or value the scenario refuses.
    """
    path = Path(task)
    if path.suffix not in (".yaml", ".yml"):
        path = tasks_dir() / f"{task}.yaml"
        if not path.is_file():
            raise ConfigError(f"--task: {str(task)!r} is not one of {task_names()} nor a YAML file")
    elif not path.is_file():
        raise ConfigError(f"--task: {str(path)!r} does not exist")
    data = yaml_load(path.read_text()) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"--task: {str(path)!r} holds {type(data).__name__}; a task is a mapping of scenario fields")
    scenario(data, path.stem)
    return data


def scenario(config: dict[str, Any], name: str) -> ScenarioConfig:
    """The scenario of a task's config, or a ``ConfigError`` naming the task and the field."""
    try:
        return scenario_from(None, **config)
    except TypeError as exc:  # an unknown field, worded as Python words a keyword
        raise ConfigError(f"task {name}: {exc}") from None
    except ConfigError as exc:
        raise ConfigError(f"task {name}: {exc}") from None


class MarlMecTaskClass(TaskClass):  # type: ignore[misc]
    """A task of the family: ``config`` holds scenario fields (the paper's values for the rest).

    :raises ConfigError: when a field is unknown or out of its range.
    """

    def __init__(self, name: str, config: dict[str, Any] | None) -> None:
        super().__init__(name, dict(config or {}))
        self.scenario = scenario(self.config, name)

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any
    ) -> Callable[[], EnvBase]:
        sc = self.scenario
        return lambda: MecTorchEnv(sc, num_envs, seed=seed, device=device)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return False  # BenchMARL's videos need torchvision; the env's frames are the project's own (``render``)

    def max_steps(self, env: EnvBase) -> int:
        return int(self.scenario.num_slots)

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return dict(env.group_map)

    def observation_spec(self, env: EnvBase) -> Composite:
        spec = env.full_observation_spec_unbatched.clone()
        del spec["state"]
        return spec

    def state_spec(self, env: EnvBase) -> Composite:
        return Composite({"state": env.full_observation_spec_unbatched["state"].clone()})

    def info_spec(self, env: EnvBase) -> Composite | None:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None  # every agent acts every slot

    @staticmethod
    def env_name() -> str:
        return ENV_NAME


class MarlMecTask(Task):  # type: ignore[misc]
    """The named tasks, as BenchMARL enumerates an environment's tasks; ``get_from_yaml()`` reads
    ``configs/benchmarl/<name>.yaml`` (BenchMARL's own reads its package's folder)."""

    PAPER = None
    USERS_9 = None
    UAVS_2 = None

    @staticmethod
    def associated_class() -> type[MarlMecTaskClass]:
        return MarlMecTaskClass

    def get_from_yaml(self, path: str | None = None) -> MarlMecTaskClass:
        return self.get_task(config=task_config(path or self.name.lower()))
