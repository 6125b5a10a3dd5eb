import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def paper():
    from marl_mec.config import ScenarioConfig

    return ScenarioConfig()
