"""The envs inside the loops people actually write: Gymnasium's and SB3's episode wrappers, SB3 PPO on the id,
SuperSuit + SB3 with one shared policy on the parallel env. ``info["episode"]`` is the wrappers' key
({"r", "l", "t"}); ours is ``info["episode_totals"]`` and must arrive beside it."""

import gymnasium as gym
import numpy as np
import pytest
import supersuit as ss
import torch
from gymnasium.wrappers import RecordEpisodeStatistics
from gymnasium.wrappers.vector import RecordEpisodeStatistics as VectorRecordEpisodeStatistics
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecMonitor

import marl_mec  # noqa: F401 - registers the ids
from marl_mec.envs import parallel_env

ID = "marl_mec/UavMec-v0"
SMALL = dict(num_users=3, num_slots=10)


def test_record_episode_statistics_over_gym_make():
    env = RecordEpisodeStatistics(gym.make(ID, **SMALL))
    env.reset(seed=0)
    for _episode in range(2):
        total, n = 0.0, 0
        while True:
            _, r, term, trunc, info = env.step(env.action_space.sample())
            total, n = total + r, n + 1
            if term or trunc:
                break
        assert set(info["episode"]) == {"r", "l", "t"} and info["episode"]["l"] == n == 10
        assert info["episode"]["r"] == pytest.approx(total)
        assert info["episode_totals"]["return"] == pytest.approx(total) and info["episode_totals"]["energy_J"] > 0
        env.reset()
    env.close()


@pytest.mark.parametrize("mode", ["vector_entry_point", "sync"])
def test_record_episode_statistics_over_make_vec(mode):
    env = VectorRecordEpisodeStatistics(gym.make_vec(ID, num_envs=3, vectorization_mode=mode, **SMALL))
    env.reset(seed=0)
    totals = np.zeros(3)
    for t in range(10):
        _, r, term, trunc, infos = env.step(env.action_space.sample())
        totals += r
    assert trunc.all() and infos["_episode"].all() and infos["_episode_totals"].all()
    np.testing.assert_allclose(infos["episode"]["r"], totals)
    np.testing.assert_allclose(infos["episode_totals"]["return"], totals)
    assert (infos["episode_totals"]["energy_J"] > 0).all() and (infos["episode"]["l"] == 10).all()
    env.step(env.action_space.sample())  # next-step autoreset goes through the wrapper too
    env.close()


def test_sb3_monitor_keeps_both_keys():
    env = Monitor(gym.make(ID, **SMALL))
    env.reset(seed=0)
    for _ in range(10):
        *_, info = env.step(env.action_space.sample())
    assert set(info["episode"]) == {"r", "l", "t"} and "energy_J" in info["episode_totals"]


class InfoRecorder(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.totals: list[dict] = []

    def _on_step(self) -> bool:
        self.totals += [i["episode_totals"] for i in self.locals["infos"] if "episode_totals" in i]
        return True


def test_sb3_ppo_learns_on_make_vec_env():
    vec = make_vec_env(ID, n_envs=2, seed=0, env_kwargs=SMALL)
    try:
        model = PPO(
            "MlpPolicy",
            vec,
            n_steps=256,
            batch_size=128,
            n_epochs=2,
            seed=0,
            device="cpu",
            policy_kwargs=dict(net_arch=[32, 32]),
        )
        rec = InfoRecorder()
        model.learn(total_timesteps=2048, callback=rec)
    finally:
        vec.close()
    assert len(model.ep_info_buffer) >= 100 and all(set(e) >= {"r", "l"} for e in model.ep_info_buffer)
    assert len(rec.totals) >= 200 and all(t["energy_J"] > 0 for t in rec.totals)


@pytest.mark.parametrize("monitor", [False, True])
def test_supersuit_shared_policy_ppo_on_the_parallel_env(monitor):
    env = parallel_env(**SMALL)  # 1 UAV (obs 11, act 6) and 3 users (obs 9, act 2)
    env = ss.agent_indicator_v0(ss.pad_action_space_v0(ss.pad_observations_v0(env)))
    sb3_vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), 2, num_cpus=0, base_class="stable_baselines3")
    vec = VecMonitor(sb3_vec) if monitor else sb3_vec
    try:
        assert vec.num_envs == 2 * 4  # SuperSuit counts agents x copies
        sb3_vec.venv.reset(seed=0)  # SB3's seed() fails on SuperSuit's ConcatVecEnv: seed its reset instead
        model = PPO(
            "MlpPolicy", vec, n_steps=16, batch_size=64, n_epochs=1, device="cpu", policy_kwargs=dict(net_arch=[32, 32])
        )
        rec = InfoRecorder()
        model.learn(total_timesteps=8 * 16 * 2, callback=rec)  # 32 env steps per copy: 3 episode ends
    finally:
        vec.close()
    assert len(rec.totals) >= 8 * 3 and all(t["energy_J"] > 0 for t in rec.totals)
    if monitor:
        assert len(model.ep_info_buffer) >= 8 * 3 and all(set(e) >= {"r", "l", "t"} for e in model.ep_info_buffer)
    else:
        assert len(model.ep_info_buffer) == 0  # nothing wrote "episode": ours never pretends to be the wrapper's


def test_spaces_are_float32_and_the_action_box_symmetric():
    import warnings

    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3.common.env_checker import check_env

    env = gym.make(ID)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any warning of either checker fails the test
        check_env(env)
        gym_check_env(gym.make(ID).unwrapped)
    assert env.action_space.dtype == np.float32 and env.observation_space.dtype == np.float32
    assert (env.action_space.low == -1).all() and (env.action_space.high == 1).all()
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    par = parallel_env(**SMALL)
    obs, _ = par.reset(seed=0)
    for agent in par.agents:
        space = par.action_space(agent)
        assert space.dtype == np.float32 and (space.low == -1).all() and (space.high == 1).all()
        assert obs[agent].dtype == np.float32 and par.observation_space(agent).contains(obs[agent])
    assert par.state().dtype == np.float32 and par.state_space.contains(par.state())


def test_unknown_keyword_is_a_type_error_naming_it():
    from marl_mec.envs import MecEnv

    with pytest.raises(TypeError, match=r"unexpected keyword argument 'num_user'.*did you mean 'num_users'"):
        MecEnv(num_user=3)
    with pytest.raises(ValueError, match=r"scenario.num_users: 0 is out of range"):  # a bad value stays a ConfigError
        MecEnv(num_users=0)


def test_torchrl_gym_and_pettingzoo_wrappers():
    """TorchRL's ``GymEnv`` on the id (it probes the constructor with ``frameskip=``, expecting a ``TypeError``)
    and its ``PettingZooWrapper`` on the parallel env, which groups the agents by name (``uav``, ``user``)."""
    torchrl_envs = pytest.importorskip("torchrl.envs")
    env = torchrl_envs.GymEnv(ID, **SMALL)
    torchrl_envs.check_env_specs(env)
    assert env.action_spec.dtype == torch.float32 and float(env.action_spec.space.low.min()) == -1.0
    td = env.rollout(12, break_when_any_done=False)  # through the truncation after 10 slots
    assert td["next", "truncated"][9].all() and (td["next", "reward"] < 0).all()
    par = torchrl_envs.PettingZooWrapper(parallel_env(**SMALL), use_mask=True)
    torchrl_envs.check_env_specs(par)
    td = par.rollout(10)
    assert td["uav", "action"].shape == (10, 1, 6) and td["user", "action"].shape == (10, 3, 2)
    assert td["next", "user", "reward"].shape == (10, 3, 1)


def test_policies_and_collectors_name_a_space_they_cannot_act_in():
    """Every learner here acts in a Box: a discrete space is refused at construction, naming the field, not deep
    inside the first action."""
    from gymnasium import spaces

    from marl_mec.algos.policy import ActorPolicy, RandomPolicy
    from marl_mec.training.collect import GymCollector

    discrete = spaces.Discrete(3)
    for make in (lambda: RandomPolicy(discrete), lambda: ActorPolicy(torch.nn.Identity(), discrete)):
        with pytest.raises(TypeError, match=r"action_space: a gymnasium Box is needed .*Discrete\(3\)"):
            make()

    class DiscreteEnv(gym.Env):
        observation_space = spaces.Box(0.0, 1.0, (2,), np.float32)
        action_space = discrete

    with pytest.raises(TypeError, match="action_space: a gymnasium Box"):
        GymCollector(DiscreteEnv())
    box = spaces.Box(-1.0, 1.0, (4,), np.float32)
    assert RandomPolicy(box, seed=0).act(np.zeros(2)).shape == (4,)
