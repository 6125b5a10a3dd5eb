"""Atomic checkpoints (write to a temporary file, fsync, rename; the newest and the one before are kept), and
weights-only loading of everything the package reads back.

Loading never runs code: files are read with ``torch.load(..., weights_only=True)``, which accepts tensors,
numbers, strings, bytes, lists, tuples and dicts and refuses any other object, so a run directory from a
stranger is safe to ``evaluate`` or ``--resume``. Numpy arrays travel as tensors (``to_tensors`` /
``to_arrays``), generators as their state dicts, the env as its state, the config as its plain dict.
"""

from __future__ import annotations

import hashlib
import io
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

FORMAT = (
    3  # 3: populations (members stacked). 2 (marl-mec 0.2, solo) and 1 (0.1, pickled objects) are refused, not migrated
)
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
    payload = load_weights_only(io.BytesIO(body), path)
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise CheckpointError(
            f"checkpoint {str(path)!r} is not a marl-mec checkpoint of format {FORMAT} (found format {found!r}); "
            "checkpoints of older versions are not migrated: retrain, or resume with the version that wrote it"
        )
    return payload


def load_policy_file(path: str | Path) -> dict[str, Any]:
    """A run's exported policy (``actor.pt``): ``{"actor": state dict, "obs_dim": int, "act_dim": int, ...}``.

    :raises CheckpointError: naming the file when it is missing, not weights-only data, or not of that shape.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{str(path)!r} does not exist (the run has not finished; resume it first)")
    from marl_mec.algos.registry import POLICY_FILES  # the kinds of actor.pt and what each holds

    saved = load_weights_only(path, path)
    kind = saved.get("kind") if isinstance(saved, dict) else None
    spec = POLICY_FILES.get(kind, POLICY_FILES[None])
    sizes, weights = spec.sizes, spec.holds
    ok = (
        isinstance(saved, dict)
        and kind in POLICY_FILES
        and all(isinstance(saved.get(k), int) and saved[k] > 0 for k in sizes)
        and (
            weights != "actor"
            or (
                isinstance(saved.get("actor"), dict)
                and all(isinstance(v, torch.Tensor) for v in saved["actor"].values())
            )
        )
        and (
            weights != "reference"
            or (
                isinstance(saved.get("reference"), dict)
                and all(isinstance(v, int) for v in saved["reference"].values())
            )
        )
    )
    if not ok:
        keys = sorted(saved) if isinstance(saved, dict) else type(saved).__name__
        what = "a dict of tensors" if weights == "actor" else "a dict of ints"
        raise CheckpointError(
            f"{str(path)!r} is not a marl-mec policy file: expected the keys {weights} ({what}) "
            f"and {', '.join(sizes)} (positive ints); found {keys}"
        )
    return saved


def load_weights_only(source: str | Path | io.BytesIO, path: str | Path) -> Any:
    """``torch.load(source, weights_only=True)`` on CPU; any failure is a ``CheckpointError`` naming ``path``.

    A file whose pickle needs anything but tensors and plain data (a class, a function, a numpy array: what a
    checkpoint of format 1 or a crafted file holds) is refused before any of it is built.
    """
    try:
        return torch.load(source, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - every failure means the same to the user: not loadable data
        needed = re.search(r"GLOBAL ([\w.]+)", str(exc))
        if needed:
            reason = (
                f"it holds a Python object ({needed.group(1)}), not only tensors and plain data; refused "
                f"without running it (a checkpoint of format 1, written by marl-mec 0.1, is refused the same way)"
            )
        else:
            reason = f"it cannot be read as torch data ({type(exc).__name__}: {str(exc).splitlines()[0][:200]})"
        raise CheckpointError(f"{str(path)!r}: {reason}") from None


def map_leaves(tree: Any, fn: Callable[[Any], Any]) -> Any:
    """``fn`` applied to every leaf inside nested dicts, lists and tuples (the containers are kept)."""
    if isinstance(tree, dict):
        return {k: map_leaves(v, fn) for k, v in tree.items()}
    if isinstance(tree, list | tuple):
        return type(tree)(map_leaves(v, fn) for v in tree)
    return fn(tree)


def _to_tensor(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return torch.from_numpy(np.array(x, copy=True, order="C"))
    return x.item() if isinstance(x, np.generic) else x


def to_tensors(tree: Any) -> Any:
    """Numpy arrays and scalars inside dicts, lists and tuples turned into tensors and Python numbers (exact)."""
    return map_leaves(tree, _to_tensor)


def to_arrays(tree: Any) -> Any:
    """The inverse of ``to_tensors``: tensors inside dicts, lists and tuples turned back into numpy arrays."""
    return map_leaves(tree, lambda x: x.numpy() if isinstance(x, torch.Tensor) else x)
