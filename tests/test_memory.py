"""How a training process holds memory (``marl_mec.training.memory``): the defaults, and a user's own settings kept."""

import ctypes.util
import subprocess
import sys

import pytest

from marl_mec.training import memory


def test_hold_memory_sets_the_defaults_and_keeps_the_users_own(monkeypatch):
    for key in memory.DEFAULTS:
        monkeypatch.delenv(key, raising=False)
    monkeypatch.setenv("THP_MEM_ALLOC_ENABLE", "0")  # a user who opts out of huge pages
    held = memory.hold_memory()
    assert held == {"THP_MEM_ALLOC_ENABLE": "0", "MALLOC_MMAP_MAX_": "0", "MALLOC_TRIM_THRESHOLD_": str(2**31 - 1)}


def test_mallopt_reaches_glibc_and_a_bad_value_is_refused_quietly():
    if not sys.platform.startswith("linux") or ctypes.util.find_library("c") is None:
        pytest.skip("no glibc here: only torch's setting applies, as the module says")
    assert memory._mallopt(memory._M_MMAP_MAX, "65536")  # glibc answers 1 to a value it takes
    assert not memory._mallopt(memory._M_MMAP_MAX, "lots")


def test_a_worker_started_after_hold_memory_inherits_it(monkeypatch):
    for key in memory.DEFAULTS:
        monkeypatch.delenv(key, raising=False)
    memory.hold_memory()
    code = "import os; print(os.environ.get('THP_MEM_ALLOC_ENABLE'), os.environ.get('MALLOC_MMAP_MAX_'))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["1", "0"]
