import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


def pytest_configure(config):
    """The tests' learning check, a bandit with a known optimum, registered for the tests alone."""
    import gymnasium
    from toy_bandit import BANDIT_ID, TargetBandit

    if BANDIT_ID not in gymnasium.registry:
        gymnasium.register(id=BANDIT_ID, entry_point=TargetBandit)


@pytest.fixture(scope="session")
def paper():
    from marl_mec.config import ScenarioConfig

    return ScenarioConfig()
