"""A tiny deterministic Env for protocol tests: a point on a line, x' = x + clip(a, -1, 1).

obs = (x, a_prev); reward = x'; terminated when |x'| >= ``bound``; truncated after ``max_episode_steps``.
reset(seed) puts x at ``seed % 7`` (0 if unseeded, so resets are recognisable in the observation).
"""
from __future__ import annotations

import numpy as np

from sim_bridge.env_api import EnvSpec


class LineEnv:
    def __init__(self, max_episode_steps: int = 20, bound: float = 1e9) -> None:
        self.spec = EnvSpec(name="line", version="test-1", obs_labels=("x", "a_prev"),
                            obs_low=np.array([-100.0, -1.0], np.float32), obs_high=np.array([100.0, 1.0], np.float32),
                            act_low=np.array([-1.0], np.float32), act_high=np.array([1.0], np.float32),
                            max_episode_steps=max_episode_steps, agent_centric=("a_prev",))
        self.bound = bound
        self.x, self.t = 0.0, 0

    def reset(self, seed: int | None = None):
        self.x, self.t = float(seed % 7) if seed is not None else 0.0, 0
        return np.array([self.x, 0.0], np.float32), {}

    def step(self, action):
        a = float(np.clip(np.asarray(action, np.float64).reshape(-1)[0], -1.0, 1.0))
        self.x += a
        self.t += 1
        terminated = abs(self.x) >= self.bound
        truncated = self.t >= self.spec.max_episode_steps and not terminated
        return np.array([self.x, a], np.float32), float(self.x), terminated, truncated, {}

    def close(self) -> None:
        pass


def make_line_env(task: str, max_episode_steps: int = 20) -> LineEnv:
    """Env factory with make_env's signature (the task name selects nothing)."""
    return LineEnv(max_episode_steps=max_episode_steps)
