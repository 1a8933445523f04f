"""Synthetic demonstration data for the Stage 1 tests (no MuJoCo, no planner).

A point that moves in straight segments: each segment picks a random axis direction (like the
right-angle planner) and keeps it for 5-15 steps; velocity follows the action with a lag, ranges are
noise. So actions are predictable from (velocity, skill) and windows carry real temporal structure.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from sim_bridge.env_api import EnvSpec

N_RANGES = 4
LABELS = ("pos_x", "pos_y", "vel_x", "vel_y") + tuple(f"range_{i:02d}" for i in range(N_RANGES))


def synthetic_spec(name: str = "synthetic", labels=LABELS) -> EnvSpec:
    d = len(labels)
    low = np.array([-1.0, -1.0, -5.0, -5.0] + [0.0] * (d - 4), np.float32)
    high = np.array([20.0, 20.0, 5.0, 5.0] + [4.0] * (d - 4), np.float32)
    return EnvSpec(name=name, version="test-1", obs_labels=tuple(labels), obs_low=low, obs_high=high,
                   act_low=np.full(2, -1.0, np.float32), act_high=np.full(2, 1.0, np.float32),
                   max_episode_steps=1000, agent_centric=tuple(labels[2:]))


def synthetic_episodes(num_episodes: int = 24, min_len: int = 40, max_len: int = 120, seed: int = 0,
                       obs_dim: int = len(LABELS)) -> list[dict]:
    rng = np.random.default_rng(seed)
    dirs = np.array([[1, 0], [-1, 0], [0, 1], [0, -1]], np.float32)
    episodes = []
    for _ in range(num_episodes):
        L = int(rng.integers(min_len, max_len + 1))
        obs = np.zeros((L, obs_dim), np.float32)
        act = np.zeros((L, 2), np.float32)
        pos = rng.uniform(2, 15, size=2).astype(np.float32)
        vel = np.zeros(2, np.float32)
        t = 0
        while t < L:
            seg = int(rng.integers(5, 16))
            d = dirs[rng.integers(4)]
            for _ in range(min(seg, L - t)):
                obs[t, :2], obs[t, 2:4] = pos, vel
                obs[t, 4:] = rng.uniform(0.2, 4.0, size=obs_dim - 4)
                act[t] = np.clip(d + 0.05 * rng.standard_normal(2), -1, 1)
                vel = 0.7 * vel + 0.9 * act[t]
                pos = pos + 0.01 * vel
                t += 1
        episodes.append({
            "observations": obs, "actions": act, "rewards": np.zeros(L, np.float32),
            "terminals": np.zeros(L, bool), "timeouts": np.r_[np.zeros(L - 1, bool), True],
            "layout_seed": int(rng.integers(2**31)), "success": False,
        })
    return episodes


def as_dataset(episodes: list[dict], labels=LABELS, env_name: str = "synthetic") -> SimpleNamespace:
    """In-memory object with the DemoDataset attributes the Stage 1 code reads."""
    lengths = np.array([len(e["actions"]) for e in episodes], np.int64)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    return SimpleNamespace(
        observations=np.concatenate([e["observations"] for e in episodes]),
        actions=np.concatenate([e["actions"] for e in episodes]),
        episode_starts=starts, episode_lengths=lengths, num_episodes=len(episodes),
        layout_seeds=np.array([e["layout_seed"] for e in episodes], np.int64),
        meta={"env_name": env_name, "obs_labels": list(labels)},
        fingerprint=lambda: "synthetic",
    )
