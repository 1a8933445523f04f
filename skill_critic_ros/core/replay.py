"""Preallocated ring-buffer replay memory with seeded sampling and exact resume (ROS-free).

Every field is a fixed-shape numpy array allocated once (float32 for all real-valued data -- the
reference code stored float64 observations, NOTES defect 4). Sampling is uniform with replacement, as
in SAC, drawn from a ``numpy.random.Generator`` whose state is part of ``state_dict`` so a resumed run
draws the same batches as an uninterrupted one.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
import torch


class ReplayError(ValueError):
    """A row does not fit the buffer's fields, or the buffer cannot serve the request."""


@dataclass(frozen=True)
class Field:
    """One column of a replay buffer: per-row shape and storage dtype."""

    shape: tuple[int, ...]
    dtype: type = np.float32


class ReplayBuffer:
    """Fixed-capacity FIFO of transitions; ``sample`` returns torch tensors sharing nothing with it.

    Args:
        fields: column name -> Field (per-row shape and dtype).
        capacity: number of rows kept; the oldest rows are overwritten first.
        seed: seed of the sampling generator.
    """

    def __init__(self, fields: Mapping[str, Field], capacity: int, seed: int = 0):
        if capacity < 1:
            raise ReplayError(f"replay capacity must be >= 1, got {capacity}")
        if not fields:
            raise ReplayError("replay buffer needs at least one field")
        self.fields = dict(fields)
        self.capacity = int(capacity)
        self._data = {
            name: np.zeros((self.capacity, *f.shape), dtype=f.dtype) for name, f in self.fields.items()
        }
        self._next = 0  # row written next
        self._size = 0
        self.total_added = 0
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self._size

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in self._data.values())

    def add(self, row: Mapping[str, np.ndarray | float | int]) -> None:
        """Append one transition (a mapping with exactly the buffer's fields)."""
        self._check_keys(row)
        i = self._next
        for name, arr in self._data.items():
            value = np.asarray(row[name])
            if value.shape != arr.shape[1:]:
                raise ReplayError(
                    f"replay field '{name}': row has shape {value.shape}, expected {arr.shape[1:]}"
                )
            arr[i] = value
        self._next = (i + 1) % self.capacity
        self._size = min(self._size + 1, self.capacity)
        self.total_added += 1

    def add_batch(self, rows: Mapping[str, np.ndarray]) -> None:
        """Append n transitions given as arrays with a leading dimension n."""
        self._check_keys(rows)
        n = None
        for name, arr in self._data.items():
            value = np.asarray(rows[name])
            if value.shape[1:] != arr.shape[1:] or (n is not None and value.shape[0] != n):
                raise ReplayError(
                    f"replay field '{name}': batch has shape {value.shape}, expected (n, *{arr.shape[1:]})"
                )
            n = value.shape[0]
        assert n is not None
        keep = min(n, self.capacity)  # more rows than capacity: only the newest ones survive
        start = (self._next + n - keep) % self.capacity
        idx = (start + np.arange(keep)) % self.capacity
        for name, arr in self._data.items():
            arr[idx] = np.asarray(rows[name])[n - keep:]
        self._next = int((self._next + n) % self.capacity)
        self._size = min(self._size + n, self.capacity)
        self.total_added += n

    def sample(self, batch_size: int) -> dict[str, torch.Tensor]:
        """A uniform batch (with replacement) as a dict of CPU tensors."""
        if self._size == 0:
            raise ReplayError("cannot sample from an empty replay buffer")
        if batch_size < 1:
            raise ReplayError(f"batch_size must be >= 1, got {batch_size}")
        idx = self.rng.integers(0, self._size, size=batch_size)
        return {name: torch.from_numpy(arr[idx]) for name, arr in self._data.items()}

    def column(self, name: str) -> np.ndarray:
        """Read-only view of the stored rows of one field (oldest-first order is not guaranteed)."""
        view = self._data[name][: self._size]
        view.flags.writeable = False  # a view: the buffer itself stays writeable
        return view

    # ------------------------------------------------------------------ checkpointing
    def state_dict(self, include_contents: bool = True) -> dict:
        """Counters, sampling RNG state and (optionally) the stored rows, as weights-only types."""
        state = {
            "capacity": self.capacity,
            "fields": {n: [list(f.shape), np.dtype(f.dtype).name] for n, f in self.fields.items()},
            "next": self._next,
            "size": self._size,
            "total_added": self.total_added,
            "rng": self.rng.bit_generator.state,
            "has_contents": include_contents,
        }
        if include_contents:
            state["data"] = {n: torch.from_numpy(a[: self._size].copy()) for n, a in self._data.items()}
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore a ``state_dict``; without contents the buffer is left empty but RNG/counters restored."""
        fields = {n: [list(f.shape), np.dtype(f.dtype).name] for n, f in self.fields.items()}
        if state["capacity"] != self.capacity or state["fields"] != fields:
            raise ReplayError(
                f"replay state does not fit this buffer: capacity {state['capacity']} vs {self.capacity}, "
                f"fields {state['fields']} vs {fields}"
            )
        self.rng.bit_generator.state = state["rng"]
        self.total_added = int(state["total_added"])
        if state["has_contents"]:
            size = int(state["size"])
            for n, a in self._data.items():
                a[:size] = state["data"][n].numpy()
            self._size, self._next = size, int(state["next"])
        else:
            self._size, self._next = 0, 0

    def _check_keys(self, row: Mapping) -> None:
        if row.keys() != self._data.keys():
            missing = sorted(set(self._data) - set(row))
            extra = sorted(set(row) - set(self._data))
            raise ReplayError(f"replay row fields do not match: missing {missing}, unexpected {extra}")
