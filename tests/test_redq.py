"""REDQ: the stacked ensemble against separate MLPs, the update rules, and learning on a known optimum."""

import copy

import numpy as np
import pytest
import torch
from torch import nn

from marl_mec.algos import REDQ, EnsembleCritic, ReplayBuffer
from marl_mec.algos.networks import SquashedGaussianActor
from marl_mec.config import RedqConfig, load_config


def separate_mlps(ens: EnsembleCritic) -> list[nn.Sequential]:
    nets = []
    for i in range(ens.members):
        mods = []
        for j, layer in enumerate(ens.layers):
            lin = nn.Linear(layer.weight.shape[1], layer.weight.shape[2])
            with torch.no_grad():
                lin.weight.copy_(layer.weight[i].t())
                lin.bias.copy_(layer.bias[i, 0])
            mods.append(lin)
            if j < len(ens.layers) - 1:
                mods.append(nn.ReLU())
        nets.append(nn.Sequential(*mods).double())
    return nets


def test_stacked_ensemble_equals_separate_mlps():
    torch.manual_seed(0)
    ens = EnsembleCritic(5, 3, members=4, hidden=16, layers=2).double()
    nets = separate_mlps(ens)
    obs, act = torch.randn(32, 5, dtype=torch.float64), torch.randn(32, 3, dtype=torch.float64)
    x = torch.cat([obs, act], 1)
    q = ens(obs[None], act[None])[0]
    ref = torch.stack([n(x).squeeze(-1) for n in nets])
    assert torch.allclose(q, ref, atol=1e-6)
    # a subset of members
    idx = torch.tensor([3, 1])
    assert torch.allclose(ens(obs[None], act[None], idx[None])[0], ref[idx], atol=1e-6)
    # gradients of the summed per-member MSE
    y = torch.randn(32, dtype=torch.float64)
    ((q - y) ** 2).mean(1).sum().backward()
    for n in nets:
        ((n(x).squeeze(-1) - y) ** 2).mean().backward()
    for i, n in enumerate(nets):
        lin = [m for m in n if isinstance(m, nn.Linear)]
        for layer, single in zip(ens.layers, lin):
            assert torch.allclose(layer.weight.grad[i], single.weight.grad.t(), atol=1e-6)
            assert torch.allclose(layer.bias.grad[i, 0], single.bias.grad, atol=1e-6)
    # one Adam step: one optimiser over the stack equals X optimisers
    opt = torch.optim.Adam(ens.parameters(), lr=1e-2)
    opts = [torch.optim.Adam(n.parameters(), lr=1e-2) for n in nets]
    opt.step()
    for o in opts:
        o.step()
    q2 = ens(obs[None], act[None])[0]
    ref2 = torch.stack([n(x).squeeze(-1) for n in nets])
    assert torch.allclose(q2, ref2, atol=1e-6)


@pytest.mark.parametrize("width", [1, 2, 5, 16, 48])
@pytest.mark.parametrize("members", [1, 3])
def test_narrow_products_equal_the_batched_product(width, members):
    """``affine`` routes float32 CPU layers of fewer than ``NARROW`` outputs around ``baddbmm`` (a critic's output
    as products and sums, an actor's heads with their weights' columns contiguous): the same values and gradients,
    against the product in float64, an input shared by all members (expanded) included."""
    from marl_mec.algos.kernels import NARROW
    from marl_mec.algos.networks import EnsembleLinear

    torch.manual_seed(width)
    layer = EnsembleLinear(members, 128, width)
    for shared in (False, True):
        x = torch.randn(300, 128) if shared else torch.randn(members, 300, 128)
        x.requires_grad_(True)
        out = layer(x)
        g = torch.randn_like(out)
        out.backward(g)
        w, b = layer.weight.detach().double().requires_grad_(), layer.bias.detach().double().requires_grad_()
        x64 = x.detach().double().requires_grad_()
        ref = torch.baddbmm(b, x64.expand(members, -1, -1) if shared else x64, w)
        ref.backward(g.double())
        assert out.shape == (members, 300, width) and (width < NARROW) == (width in (1, 2, 5))
        torch.testing.assert_close(out.double(), ref.detach(), atol=1e-5, rtol=1e-5)
        for got, want in ((x.grad, x64.grad), (layer.weight.grad, w.grad), (layer.bias.grad, b.grad)):
            torch.testing.assert_close(got.double(), want, atol=1e-4, rtol=1e-5)
        layer.zero_grad()


def test_ensemble_init_like_nn_linear():
    torch.manual_seed(0)
    ens = EnsembleCritic(30, 20, members=10, hidden=128, layers=2)
    w = ens.layers[0].weight
    bound = 1 / np.sqrt(50)
    assert w.abs().max() <= bound + 1e-6 and w.std() > bound / 3
    assert not torch.equal(w[0], w[1])  # members differ


def filled_buffer(obs_dim=4, act_dim=2, n=500, seed=0, population=1):
    """``population`` members' buffers; member p holds the transitions a one-member buffer of seed + p would."""
    b = ReplayBuffer(obs_dim, act_dim, 1000, population=population)
    data = []
    for p in range(population):
        rng = np.random.default_rng(seed + p)
        data.append(
            (
                rng.random((n, obs_dim)),
                rng.uniform(-1, 1, (n, act_dim)),
                -rng.random(n),
                rng.random((n, obs_dim)),
                rng.random(n) < 0.1,
            )
        )
    b.add_batch(*(np.stack([d[i] for d in data]) for i in range(5)))
    return b


def small_cfg(**kw):
    base = dict(num_critics=5, num_target_min=2, utd_ratio=3, hidden_sizes=32, batch_size=16)
    base.update(kw)
    return RedqConfig(**base)


def test_target_uses_min_over_a_subset_and_termination_mask():
    r = REDQ(4, 2, small_cfg(), seed=0)
    b = filled_buffer()
    batch = b.sample(16, r.generators)
    gen_state = r.generators[0].get_state()
    y = r.critic_target_value(batch)
    # recompute by hand with the same random draws (the actor's noise, then the subset, from the member's generator)
    g = r.generators[0]
    g.set_state(gen_state)
    with torch.no_grad():
        a2, logp2 = r.actor(batch.next_obs, generators=[g])
        idx = torch.randperm(5, generator=g)[:2]
        all_q = r.critic_target(batch.next_obs, a2)[0]
        q = torch.minimum(all_q[idx[0]], all_q[idx[1]])
        expect = batch.rew[0] + 0.9 * (1 - batch.terminated[0]) * (q - (r.alpha[0] * logp2[0]).sum(-1))
    assert torch.allclose(y[0], expect, atol=1e-6)
    y, batch = y[0], batch._replace(rew=batch.rew[0], terminated=batch.terminated[0])
    term = batch.terminated.bool()
    assert term.any()
    assert torch.allclose(y[term], batch.rew[term])


def test_polyak_and_actor_do_not_touch_critics():
    r = REDQ(4, 2, small_cfg(polyak=0.5), seed=0)
    b = filled_buffer()
    target0 = copy.deepcopy(r.critic_target.state_dict())
    r.critic_update(b.sample(16, r.generators))
    online = r.critic.state_dict()
    for k in target0:
        assert torch.allclose(r.critic_target.state_dict()[k], 0.5 * target0[k] + 0.5 * online[k], atol=1e-6)
    critic_before = copy.deepcopy(r.critic.state_dict())
    actor_before = copy.deepcopy(r.actor.state_dict())
    alpha_before = float(r.alpha)
    r.actor_alpha_update(b.sample(16, r.generators))
    for k, v in critic_before.items():
        assert torch.equal(v, r.critic.state_dict()[k])
    assert any(not torch.equal(v, r.actor.state_dict()[k]) for k, v in actor_before.items())
    assert float(r.alpha) != alpha_before
    assert r.target_entropy == -2


def test_train_does_utd_critic_updates():
    r = REDQ(4, 2, small_cfg(utd_ratio=7), seed=0)
    stats = r.update(filled_buffer())
    assert r.updates == 7 and np.isfinite(float(stats["losses/critic"])) and float(stats["charts/alpha"]) > 0


def test_squashed_gaussian_log_prob_matches_change_of_variables():
    torch.manual_seed(0)
    actor = SquashedGaussianActor(3, 1, 16, 2)
    obs = torch.randn(1, 3).repeat(200000, 1)
    a, logp = actor(obs)
    assert a.abs().max() < 1
    # Monte Carlo: the density integrates to one -> E[1/p(a)] over the support [-1, 1] equals its length 2
    assert torch.exp(-logp).mean().item() == pytest.approx(2.0, rel=0.05)


def test_replay_buffer_ring_and_state_roundtrip():
    b = ReplayBuffer(2, 1, 3)
    for i in range(5):
        b.add_batch(
            np.full((1, 1, 2), i),
            np.full((1, 1, 1), i),
            np.full((1, 1), i),
            np.full((1, 1, 2), i + 1),
            np.zeros((1, 1)),
        )
    assert b.size == 3 and b.ptr == 2
    assert sorted(b.rew[0].tolist()) == [2.0, 3.0, 4.0]
    c = ReplayBuffer(2, 1, 3)
    c.load_state_dict(b.state_dict())
    assert torch.equal(c.obs, b.obs) and c.ptr == 2
    with pytest.raises(ValueError, match="replay buffer"):
        ReplayBuffer(3, 1, 3).load_state_dict(b.state_dict())


def test_replay_buffer_samples_each_members_own_rows_from_its_own_generator():
    P, n = 3, 50
    b = ReplayBuffer(2, 1, 40, population=P)
    rng = np.random.default_rng(0)
    b.add_batch(
        rng.random((P, n, 2)), rng.random((P, n, 1)), rng.random((P, n)), rng.random((P, n, 2)), np.zeros((P, n))
    )
    gens = [torch.Generator().manual_seed(s) for s in (5, 6, 7)]
    mirror = [torch.Generator().manual_seed(s) for s in (5, 6, 7)]
    batch = b.sample(16, gens)
    for p, g in enumerate(mirror):
        idx = torch.randint(0, b.size, (16,), generator=g)  # what member p's generator draws, by hand
        for name, field in zip(ReplayBuffer.FIELDS, batch, strict=True):
            assert torch.equal(field[p], getattr(b, name)[p, idx]), name


def bandit_config(steps=1500, **extra):
    sets = [
        "run.env=marl_mec/TargetBandit-v0",
        f"run.total_steps={steps}",
        "run.eval_every=500",
        "run.eval_episodes=20",
        "run.checkpoint_every=100000",
        "run.progress=false",
        "redq.random_steps=200",
        "redq.utd_ratio=2",
        "redq.hidden_sizes=64",
        "redq.batch_size=64",
        "redq.discount=0.0",
        "redq.actor_lr=1e-3",
        "redq.buffer_size=2000",
    ]
    return load_config(None, sets + [f"{k}={v}" for k, v in extra.items()])


@pytest.mark.parametrize("precision", ["float32", "bfloat16"])
def test_redq_learns_a_known_optimum(tmp_path, precision):
    from marl_mec.training.run import train

    summary = train(bandit_config(**{"redq.precision": precision}), tmp_path / "run")
    # uniform random actions score about -0.2; the optimum is 0
    assert summary["return_mean"] > -0.03, summary


def test_broken_learning_is_caught(tmp_path):
    """The same check with the critic's learning rate at ~zero must fail the threshold above."""
    from marl_mec.training.run import train

    summary = train(bandit_config(**{"redq.critic_lr": 1e-12}), tmp_path / "run")
    assert summary["return_mean"] < -0.03
