"""Precision (auto: bfloat16 where the hardware has it) and the CUDA path (buffer on the device, no host
synchronisation in the update, the same numbers as on the CPU)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import yaml

from marl_mec.algos import REDQ, ReplayBuffer
from marl_mec.algos import precision as prec
from marl_mec.config import RedqConfig

cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")


def test_auto_precision_follows_the_cpu_flags(monkeypatch):
    cpu = torch.device("cpu")
    monkeypatch.setattr(prec, "cpu_flags", lambda: frozenset({"avx2", "avx512f"}))
    assert prec.resolve_precision("auto", cpu) == "float32"
    for flag in ("avx512_bf16", "amx_bf16"):
        monkeypatch.setattr(prec, "cpu_flags", lambda flag=flag: frozenset({"avx2", flag}))
        assert prec.resolve_precision("auto", cpu) == "bfloat16"
    assert prec.resolve_precision("float32", cpu) == "float32" and prec.resolve_precision("bfloat16", cpu) == "bfloat16"
    with pytest.raises(ValueError, match="precision"):
        prec.resolve_precision("fp8", cpu)
    monkeypatch.setattr(prec, "cpu_flags", lambda: frozenset())
    assert REDQ(4, 2, RedqConfig(hidden_sizes=8), seed=0).precision == "float32"


def test_the_run_records_the_resolved_precision(tmp_path, monkeypatch):
    from test_redq import bandit_config

    from marl_mec.training.run import train

    for flags, expect in ((frozenset({"amx_bf16"}), "bfloat16"), (frozenset(), "float32")):
        monkeypatch.setattr(prec, "cpu_flags", lambda flags=flags: flags)
        run = tmp_path / expect
        summary = train(bandit_config(steps=60), run)
        saved = yaml.safe_load((run / "config.yaml").read_text())
        assert saved["run"]["redq"]["precision"] == expect and saved["run"]["ma_redq"]["precision"] == expect
        assert summary["precision"] == expect == json.loads((run / "summary.json").read_text())["precision"]


def test_compare_precision_smoke(tmp_path):
    from marl_mec.cli import main

    out = tmp_path / "cmp"
    assert main(["compare", "precision", "--profile", "smoke", "--out", str(out), "--workers", "1"]) == 0
    text = (out / "table.md").read_text()
    assert "REDQ, float32" in text and "REDQ, bfloat16 autocast" in text and "uniform random" in text
    for variant, expect in (("float32", "float32"), ("bfloat16", "bfloat16")):
        saved = yaml.safe_load((out / f"{variant}_seed0" / "config.yaml").read_text())
        assert saved["run"]["redq"]["precision"] == expect
    assert (out / "curves.png").stat().st_size > 3000


def _filled(device: str, obs_dim: int = 6, act_dim: int = 3, n: int = 300, population: int = 1) -> ReplayBuffer:
    rng = np.random.default_rng(0)
    P = population
    buf = ReplayBuffer(obs_dim, act_dim, 1000, device, population=P)
    buf.add_batch(
        rng.random((P, n, obs_dim)),
        rng.uniform(-1, 1, (P, n, act_dim)),
        -rng.random((P, n)),
        rng.random((P, n, obs_dim)),
        rng.random((P, n)) < 0.1,
    )
    return buf


@cuda
@pytest.mark.parametrize("population", [1, 3])
def test_cuda_update_matches_the_cpu_within_float_tolerance(population):
    cfg = RedqConfig(num_critics=4, num_target_min=4, hidden_sizes=32, batch_size=64, utd_ratio=2, precision="float32")
    seeds = list(range(population))
    cpu, gpu = REDQ(6, 3, cfg, "cpu", seed=seeds), REDQ(6, 3, cfg, "cuda", seed=seeds)
    for name in ("actor", "critic", "critic_target"):
        getattr(gpu, name).load_state_dict(getattr(cpu, name).state_dict())
    batch = _filled("cpu", population=population).sample(64, [torch.Generator().manual_seed(s) for s in seeds])
    on_gpu = type(batch)(*(t.cuda() for t in batch))
    with torch.no_grad():  # the next actions drawn once on the CPU (the two devices' noise streams differ)
        next_a, next_logp = cpu.actor(batch.next_obs, generators=cpu.generators)
    # Y = X: the min is over every target member, so the random subset cannot differ between the devices.
    loss_cpu = cpu.critic_update(batch, (next_a, next_logp))
    loss_gpu = gpu.critic_update(on_gpu, (next_a.cuda(), next_logp.cuda()))
    assert torch.allclose(loss_cpu, loss_gpu.cpu(), rtol=1e-4, atol=1e-5)
    for a, b in zip(cpu.critic.parameters(), gpu.critic.parameters(), strict=True):
        assert torch.allclose(a, b.cpu(), rtol=1e-4, atol=1e-5)
    obs = batch.obs[:, :8]
    assert torch.allclose(cpu.act(obs, deterministic=True), gpu.act(obs.cuda(), deterministic=True).cpu(), atol=1e-5)


@cuda
@pytest.mark.parametrize("population", [1, 3])
def test_cuda_update_never_synchronises_with_the_host(population):
    cfg = RedqConfig(num_critics=4, num_target_min=2, hidden_sizes=32, batch_size=64, utd_ratio=4)
    learner, buf = REDQ(6, 3, cfg, "cuda", seed=list(range(population))), _filled("cuda", population=population)
    assert buf.obs.device.type == "cuda"
    learner.update(buf)  # warm-up: lazy initialisation may synchronise once
    torch.cuda.synchronize()
    torch.cuda.set_sync_debug_mode("error")
    try:
        stats = learner.update(buf)
    finally:
        torch.cuda.set_sync_debug_mode("default")
    assert all(v.device.type == "cuda" for v in stats.values())  # read by the loop only when it logs


@cuda
def test_a_tiny_cuda_run_trains_and_records_its_device(tmp_path):
    from test_redq import bandit_config

    from marl_mec.training.run import train

    summary = train(bandit_config(steps=300, **{"run.device": "cuda"}), tmp_path / "run")
    assert summary["device"].startswith("cuda") and np.isfinite(summary["return_mean"])


def test_the_bfloat16_relu_is_relu_in_values_and_gradients():
    from marl_mec.algos.kernels import relu_

    x = torch.tensor([-3.0, -1e-30, -0.0, 0.0, 1e-30, 0.5, 7.0, -2.5] * 40, dtype=torch.bfloat16)
    x = x[torch.randperm(x.numel(), generator=torch.Generator().manual_seed(0))].reshape(4, 80)
    w = torch.randn(4, 80, dtype=torch.bfloat16)
    mine, theirs = (x.clone().requires_grad_(True) for _ in range(2))
    out_mine, out_theirs = relu_(mine * 1), torch.relu(theirs * 1)  # * 1: in place on a non-leaf, as in a layer
    assert torch.equal(out_mine, out_theirs) and (out_mine >= 0).all() and out_mine.dtype == torch.bfloat16
    (out_mine * w).sum().backward()
    (out_theirs * w).sum().backward()
    assert torch.equal(mine.grad, theirs.grad) and (mine.grad[x <= 0] == 0).all() and (mine.grad[x > 0] != 0).any()


def _tiny_redq(compile_: bool, precision: str = "float32") -> REDQ:
    cfg = RedqConfig(
        num_critics=3,
        num_target_min=2,
        hidden_sizes=16,
        batch_size=32,
        utd_ratio=2,
        precision=precision,
        compile=compile_,
    )
    return REDQ(6, 3, cfg, "cpu", seed=[0, 1])


def test_the_compiled_critic_update_equals_eager_and_repeats_itself():
    if (why := prec.compile_blocker(torch.device("cpu"))) is not None:
        pytest.skip(why)
    eager, comp, again = _tiny_redq(False), _tiny_redq(True), _tiny_redq(True)
    buf = _filled("cpu", population=2)
    for learner in (eager, comp, again):
        for _ in range(3):
            learner.update(buf)
    for net in ("critic", "actor"):
        nets = (getattr(x, net).parameters() for x in (eager, comp, again))
        for a, b, c in zip(*nets, strict=True):
            assert torch.allclose(a, b, rtol=1e-4, atol=1e-6) and torch.equal(b, c), net
    assert not all(
        torch.equal(a, b) for a, b in zip(_tiny_redq(False).critic.parameters(), comp.critic.parameters(), strict=True)
    )


def test_compile_without_a_compiler_is_a_named_config_error(monkeypatch):
    from marl_mec.config import ConfigError, load_config
    from marl_mec.training import resolve

    monkeypatch.setattr(resolve, "compile_blocker", lambda device: "torch.compile on CPU needs a C++ compiler")
    with pytest.raises(ConfigError, match=r"run\.redq\.compile: true, but torch.compile on CPU needs a C\+\+ compiler"):
        resolve.resolve_run(load_config(None, ["redq.compile=true"]))
    resolve.resolve_run(load_config(None, ["ma_redq.compile=true"]))  # the learner that runs (redq) does not compile


def test_compiling_after_supersuit_and_sb3_are_imported():
    """SuperSuit's module ``__getattr__`` raises ImportError, which broke the FX graph cache's pickling of the
    compiled graph once SuperSuit sat early in ``sys.modules`` (as after test_ecosystem's imports); run the two
    tests that showed it in a fresh interpreter, in that order."""
    import subprocess
    import sys
    from pathlib import Path

    if (why := prec.compile_blocker(torch.device("cpu"))) is not None:
        pytest.skip(why)
    here = Path(__file__).parent
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            f"{here / 'test_ecosystem.py'}::test_unknown_keyword_is_a_type_error_naming_it",
            f"{here / 'test_precision_device.py'}::test_the_compiled_critic_update_equals_eager_and_repeats_itself",
        ],
        capture_output=True,
        text=True,
        cwd=here.parent,
    )
    assert done.returncode == 0, done.stdout[-3000:]
