"""Stopping a training process the way a user or a scheduler does: SIGTERM once it is under way."""

from __future__ import annotations

import signal
import subprocess
import time
from collections.abc import Mapping, Sequence
from pathlib import Path


def sigterm_when(args: Sequence[str], ready: Path, env: Mapping[str, str] | None = None, timeout: float = 120):
    """Start ``args``, send it SIGTERM as soon as ``ready`` exists (an event, not a fixed sleep: training is under
    way), and return its exit status and standard error."""
    proc = subprocess.Popen(list(args), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + timeout
        while not ready.exists():
            assert proc.poll() is None and time.monotonic() < deadline, f"the run ended or stalled before {ready.name}"
            time.sleep(0.02)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=timeout)
        return proc.returncode, err
    finally:
        if proc.poll() is None:  # a failed test leaves no training process behind
            proc.kill()
            proc.communicate()
