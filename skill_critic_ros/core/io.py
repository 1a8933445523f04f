"""Checkpoint I/O shared by Stage 1 and Stage 2: atomic writes, safe loads (ROS-free)."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import torch


class CheckpointError(RuntimeError):
    """A checkpoint is unreadable or does not fit what it is loaded into."""


class CheckpointMismatchError(CheckpointError):
    """A checkpoint was made for another environment layout, model size or algorithm."""


def atomic_torch_save(obj: Any, path: str | os.PathLike) -> Path:
    """torch.save to a temp file in the same directory, fsync, then os.replace: never a torn file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(obj, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def safe_torch_load(path: str | os.PathLike, mmap: bool = False) -> Any:
    """torch.load with weights_only=True (tensors and plain containers only), mapped to CPU; with ``mmap``
    the tensors stay in the file until read (cheap when only a counter of a large checkpoint is wanted)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint not found: {path}")
    try:
        return torch.load(path, map_location="cpu", weights_only=True, mmap=mmap)
    except Exception as e:  # corrupted file or a non-weights payload
        raise CheckpointError(f"cannot load checkpoint {path}: {e}") from e
