"""Environment interface shared by every simulation (ROS-free).

Gymnasium-like, without a gymnasium dependency: ``reset(seed) -> (obs, info)`` and
``step(action) -> (obs, reward, terminated, truncated, info)``. The environment applies its own time
limit and reports it as truncation, never as termination.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class EnvSpec:
    """Static description of an environment: what a policy, a dataset and a checkpoint agree on."""

    name: str
    version: str
    obs_labels: tuple[str, ...]
    obs_low: np.ndarray
    obs_high: np.ndarray
    act_low: np.ndarray
    act_high: np.ndarray
    max_episode_steps: int
    agent_centric: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        for name in ("obs_low", "obs_high", "act_low", "act_high"):
            arr = np.asarray(getattr(self, name), dtype=np.float32)
            if arr.ndim != 1 or not np.all(np.isfinite(arr)):
                raise ValueError(f"EnvSpec.{name} must be a finite 1-D array, got {arr!r}")
            object.__setattr__(self, name, arr)
        if len(self.obs_labels) != self.obs_low.shape[0] or self.obs_low.shape != self.obs_high.shape:
            raise ValueError("EnvSpec: obs_labels, obs_low and obs_high must have the same length")
        if self.act_low.shape != self.act_high.shape:
            raise ValueError("EnvSpec: act_low and act_high must have the same shape")
        if len(set(self.obs_labels)) != len(self.obs_labels):
            raise ValueError("EnvSpec: obs_labels must be unique")
        unknown = [lab for lab in self.agent_centric if lab not in self.obs_labels]
        if unknown:
            raise ValueError(f"EnvSpec: agent_centric labels not in obs_labels: {unknown}")
        if self.max_episode_steps < 1:
            raise ValueError("EnvSpec: max_episode_steps must be >= 1")

    @property
    def obs_dim(self) -> int:
        return int(self.obs_low.shape[0])

    @property
    def act_dim(self) -> int:
        return int(self.act_low.shape[0])

    @property
    def agent_centric_idx(self) -> tuple[int, ...]:
        return tuple(self.obs_labels.index(lab) for lab in self.agent_centric)

    def to_dict(self) -> dict:
        """Plain-type form (for checkpoints, dataset attributes and messages)."""
        return {
            "name": self.name,
            "version": self.version,
            "obs_labels": list(self.obs_labels),
            "obs_low": self.obs_low.tolist(),
            "obs_high": self.obs_high.tolist(),
            "act_low": self.act_low.tolist(),
            "act_high": self.act_high.tolist(),
            "max_episode_steps": int(self.max_episode_steps),
            "agent_centric": list(self.agent_centric),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "EnvSpec":
        return cls(
            name=d["name"],
            version=d["version"],
            obs_labels=tuple(d["obs_labels"]),
            obs_low=np.asarray(d["obs_low"], np.float32),
            obs_high=np.asarray(d["obs_high"], np.float32),
            act_low=np.asarray(d["act_low"], np.float32),
            act_high=np.asarray(d["act_high"], np.float32),
            max_episode_steps=int(d["max_episode_steps"]),
            agent_centric=tuple(d.get("agent_centric", ())),
        )


def episode_seed(base_seed: int, episode: int) -> int:
    """Reset seed of training episode ``episode`` of a run seeded with ``base_seed``.

    The single derivation shared by the in-process runner and sim_bridge (``episode_seeds: derived``), so
    both meet the same episodes; distinct for every (seed, episode) with episode < 1_000_003.
    """
    return int(base_seed) * 1_000_003 + int(episode)


@runtime_checkable
class Env(Protocol):
    spec: EnvSpec

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict]: ...

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]: ...

    def close(self) -> None: ...
