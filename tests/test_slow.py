"""Slow training checks, kept out of CI: ``pytest -m slow``."""

from pathlib import Path

import pytest

from marl_mec.config import load_config
from marl_mec.experiments.train import train

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_redq_pendulum_5000_steps(tmp_path):
    summary = train(load_config(ROOT / "configs" / "pendulum.yaml", ["run.progress=false"]), tmp_path / "pendulum")
    print(summary)
    assert summary["return_mean"] >= -250.0, summary
