"""Windows of H consecutive steps from a demonstration dataset, never crossing an episode boundary.

A window starting at flat index t of episode e (start s_e, length L_e) is valid iff
s_e <= t and t + H <= s_e + L_e; episodes shorter than H contribute none. The sampler holds the
observations and actions of the whole dataset as float32 tensors and gathers windows by index, so a
batch is one ``index_select``. Episode-level train/validation splits keep windows of one episode on one
side only (neighbouring windows overlap in H-1 steps, so a window-level split would leak).
"""
from __future__ import annotations

from typing import Iterator, Sequence

import numpy as np
import torch


def valid_window_starts(
    episode_starts: np.ndarray, episode_lengths: np.ndarray, H: int, episodes: Sequence[int] | None = None
) -> np.ndarray:
    """Flat indices t at which a full H-step window lies inside one episode (int64, sorted by episode)."""
    if H < 1:
        raise ValueError(f"window length H must be >= 1, got {H}")
    starts = np.asarray(episode_starts, np.int64)
    lengths = np.asarray(episode_lengths, np.int64)
    ids = range(len(starts)) if episodes is None else episodes
    parts = [starts[e] + np.arange(lengths[e] - H + 1, dtype=np.int64) for e in ids if lengths[e] >= H]
    return np.concatenate(parts) if parts else np.zeros(0, np.int64)


def split_episodes(num_episodes: int, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Random episode-level split (train_ids, val_ids); at least one episode on each side when E >= 2."""
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction must be in [0, 1), got {val_fraction}")
    perm = np.random.default_rng(seed).permutation(num_episodes)
    n_val = int(round(val_fraction * num_episodes))
    if val_fraction > 0 and num_episodes >= 2:
        n_val = min(max(n_val, 1), num_episodes - 1)
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])


class WindowSampler:
    """Draws (obs, actions) windows of shape (B, H, D) / (B, H, A) from chosen episodes of a dataset.

    ``dataset`` is anything with ``observations``, ``actions``, ``episode_starts`` and
    ``episode_lengths`` arrays (a ``sim_bridge.dataset.DemoDataset``). All randomness comes from the
    sampler's own seeded generator, so the sequence of batches is a function of the seed alone.
    """

    def __init__(self, dataset, H: int, episodes: Sequence[int] | None = None, seed: int = 0) -> None:
        self.H = int(H)
        self.obs = torch.as_tensor(np.ascontiguousarray(dataset.observations, dtype=np.float32))
        self.actions = torch.as_tensor(np.ascontiguousarray(dataset.actions, dtype=np.float32))
        if self.obs.ndim != 2 or self.actions.ndim != 2 or self.obs.shape[0] != self.actions.shape[0]:
            raise ValueError(
                f"dataset arrays must be (N, D) and (N, A): observations {tuple(self.obs.shape)}, "
                f"actions {tuple(self.actions.shape)}"
            )
        self.starts = torch.as_tensor(
            valid_window_starts(dataset.episode_starts, dataset.episode_lengths, self.H, episodes)
        )
        self._offsets = torch.arange(self.H, dtype=torch.long)
        self._rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        """Number of distinct windows."""
        return int(self.starts.numel())

    def gather(self, window_ids: torch.Tensor | np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """Windows number ``window_ids`` (indices into the valid starts): obs (B, H, D), actions (B, H, A)."""
        t = self.starts[torch.as_tensor(window_ids, dtype=torch.long)]
        idx = (t[:, None] + self._offsets).reshape(-1)
        B = t.numel()
        return (
            self.obs.index_select(0, idx).reshape(B, self.H, -1),
            self.actions.index_select(0, idx).reshape(B, self.H, -1),
        )

    def sample(self, batch_size: int) -> tuple[torch.Tensor, torch.Tensor]:
        """A batch of windows drawn uniformly with replacement."""
        self._require_windows()
        return self.gather(self._rng.integers(0, len(self), size=batch_size))

    def epoch(
        self, batch_size: int, max_batches: int | None = None, shuffle: bool = True, drop_last: bool = False
    ) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
        """One pass over all windows in batches, at most ``max_batches`` of them.

        With ``drop_last`` the incomplete last batch is skipped (unless it would be the only one).
        """
        self._require_windows()
        order = self._rng.permutation(len(self)) if shuffle else np.arange(len(self))
        for b in range(self.num_batches(batch_size, max_batches, drop_last)):
            yield self.gather(order[b * batch_size : (b + 1) * batch_size])

    def num_batches(self, batch_size: int, max_batches: int | None = None, drop_last: bool = False) -> int:
        """Batches in one pass (see ``epoch``)."""
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        n = len(self) // batch_size if drop_last and len(self) >= batch_size else -(-len(self) // batch_size)
        return min(n, max_batches) if max_batches else n

    def _require_windows(self) -> None:
        if len(self) == 0:
            raise ValueError(f"no episode has at least H = {self.H} steps: no windows to sample")
