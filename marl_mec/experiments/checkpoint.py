"""Atomic checkpoints: write to a temporary file, fsync, rename; the newest and the one before are kept."""

from __future__ import annotations

import hashlib
import io
import os
from pathlib import Path
from typing import Any

import torch

FORMAT = 1
LATEST, PREVIOUS = "latest.pt", "previous.pt"


class CheckpointError(RuntimeError):
    """A checkpoint is missing, corrupt or does not belong to this run; nothing was loaded."""


def save_checkpoint(directory: Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` as ``directory/latest.pt`` atomically, keeping the former latest as ``previous.pt``."""
    directory.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    torch.save(payload, buf)
    data = buf.getvalue()
    digest = hashlib.sha256(data).hexdigest().encode()
    tmp = directory / f".{LATEST}.tmp"
    with open(tmp, "wb") as f:
        f.write(data)
        f.write(b"\n#sha256:" + digest)
        f.flush()
        os.fsync(f.fileno())
    latest = directory / LATEST
    if latest.exists():
        os.replace(latest, directory / PREVIOUS)
    os.replace(tmp, latest)
    return latest


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Read and verify a checkpoint file (or a run's ``checkpoints/latest.pt`` given the run directory)."""
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoints" / LATEST if (path / "checkpoints").is_dir() else path / LATEST
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist")
    raw = path.read_bytes()
    body, sep, digest = raw.rpartition(b"\n#sha256:")
    if not sep or hashlib.sha256(body).hexdigest().encode() != digest:
        raise CheckpointError(
            f"checkpoint {str(path)!r} is corrupt or truncated (checksum mismatch); "
            f"{PREVIOUS} beside it is the last good one"
        )
    try:
        payload = torch.load(io.BytesIO(body), map_location="cpu", weights_only=False)
    except Exception as exc:  # noqa: BLE001 - any unpickling failure means the same to the user
        raise CheckpointError(f"checkpoint {str(path)!r} cannot be read: {exc}") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {str(path)!r} is not a marl-mec checkpoint of format {FORMAT}")
    return payload
