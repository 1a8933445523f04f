"""Any Gymnasium environment with a continuous (Box) action space as a skill_critic_ros ``Env`` (ROS-free).

``GymEnv(env_id)`` wraps ``gymnasium.make(env_id)`` into the project's environment API
(sim_bridge/env_api.py): a flat float32 observation with one label per element, an ``EnvSpec`` with
finite bounds, the env's own time limit reported as truncation (never together with termination).

Why the action box is rescaled (``action_scaling``, on by default): the Stage 2 policies and the Stage 1
decoder emit tanh-squashed actions in [-1, 1]^A (``core.algo.check_action_box``), while Gymnasium boxes
are arbitrary (Pendulum-v1: [-2, 2]). With scaling the served action box is [-1, 1]^A and
``step`` maps it linearly onto the env's box, so the policies stay environment-agnostic; without it the
env's box is served as it is (for policies that already act in the env's units).

Why infinite observation bounds are replaced (``obs_bound``): ``EnvSpec`` bounds are used for input
normalisation and must be finite; an unbounded element gets [-obs_bound, obs_bound] instead.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from sim_bridge.env_api import EnvSpec


def default_obs_labels(n: int) -> tuple[str, ...]:
    """``obs_00 .. obs_{n-1}`` (zero-padded so the labels sort in order)."""
    width = max(2, len(str(n - 1)))
    return tuple(f"obs_{i:0{width}d}" for i in range(n))


class GymEnv:
    """``gymnasium.make(env_id, **make_kwargs)`` behind the project's Env protocol.

    Args:
        env_id: registered Gymnasium id, e.g. ``"Pendulum-v1"``.
        make_kwargs: extra keyword arguments of ``gymnasium.make`` (e.g. ``{"g": 9.81}``).
        max_episode_steps: time limit; 0 = the env's registered limit (an env without one needs a value).
        obs_labels: one label per observation element; empty = ``obs_00 ..``.
        agent_centric: labels of the features that generalise across tasks (read by the skill priors);
            empty = every observation element.
        obs_bound: replaces infinite observation bounds by +-obs_bound.
        action_scaling: serve [-1, 1]^A and map it linearly onto the env's action box (see module doc).
        dt: simulated seconds per step; 0 = the env's own (``env.unwrapped.dt``, else 1 / render_fps).

    Raises ValueError (naming the setting) for spaces this bridge cannot serve.
    """

    def __init__(self, env_id: str, make_kwargs: Mapping[str, Any] | None = None, max_episode_steps: int = 0,
                 obs_labels: Sequence[str] = (), agent_centric: Sequence[str] = (), obs_bound: float = 10.0,
                 action_scaling: bool = True, dt: float = 0.0) -> None:
        import gymnasium
        from gymnasium import spaces

        kwargs = dict(make_kwargs or {})
        if max_episode_steps > 0:
            kwargs["max_episode_steps"] = int(max_episode_steps)
        self._env = gymnasium.make(env_id, **kwargs)  # gymnasium.error.Error for unknown ids
        obs_space, act_space = self._env.observation_space, self._env.action_space
        if not isinstance(act_space, spaces.Box) or len(act_space.shape) != 1:
            raise ValueError(f"env '{env_id}': action space {act_space} is not a 1-D Box (continuous actions)")
        if not isinstance(obs_space, spaces.Box):
            raise ValueError(f"env '{env_id}': observation space {obs_space} is not a Box")
        if not (np.all(np.isfinite(act_space.low)) and np.all(np.isfinite(act_space.high))):
            raise ValueError(f"env '{env_id}': the action box {act_space} is unbounded")
        limit = max_episode_steps or (self._env.spec.max_episode_steps if self._env.spec else None)
        if not limit:
            raise ValueError(f"env '{env_id}' has no time limit of its own: set max_episode_steps")
        if not (math.isfinite(obs_bound) and obs_bound > 0):
            raise ValueError(f"obs_bound = {obs_bound!r}: must be a positive number")

        n_obs = int(np.prod(obs_space.shape))
        labels = tuple(obs_labels) if obs_labels else default_obs_labels(n_obs)
        if len(labels) != n_obs:
            raise ValueError(f"env '{env_id}': {len(labels)} obs_labels for {n_obs} observation elements")
        obs_low = np.asarray(obs_space.low, np.float64).reshape(-1)
        obs_high = np.asarray(obs_space.high, np.float64).reshape(-1)
        obs_low = np.where(np.isfinite(obs_low), obs_low, -obs_bound).astype(np.float32)
        obs_high = np.where(np.isfinite(obs_high), obs_high, obs_bound).astype(np.float32)

        self.env_low = np.asarray(act_space.low, np.float64)
        self.env_high = np.asarray(act_space.high, np.float64)
        self.action_scaling = bool(action_scaling)
        a_low = -np.ones_like(self.env_low) if action_scaling else self.env_low
        a_high = np.ones_like(self.env_high) if action_scaling else self.env_high

        self.spec = EnvSpec(
            name=env_id,
            version=f"gymnasium-{gymnasium.__version__}",  # the dynamics are the installed gymnasium's
            obs_labels=labels,
            obs_low=obs_low,
            obs_high=obs_high,
            act_low=a_low.astype(np.float32),
            act_high=a_high.astype(np.float32),
            max_episode_steps=int(limit),
            agent_centric=tuple(agent_centric) if agent_centric else labels,
        )
        self.dt = float(dt) if dt > 0 else self._env_dt(env_id)

    def _env_dt(self, env_id: str) -> float:
        env_dt = getattr(self._env.unwrapped, "dt", None)
        if env_dt is None:
            fps = (self._env.metadata or {}).get("render_fps")
            env_dt = 1.0 / fps if fps else None
        if env_dt is None or not float(env_dt) > 0:
            raise ValueError(f"env '{env_id}' does not say how long a step takes: set dt")
        return float(env_dt)

    def to_env_action(self, action: np.ndarray) -> np.ndarray:
        """Served action (clipped to the served box) -> the env's action box."""
        a = np.clip(np.asarray(action, np.float64).reshape(-1), self.spec.act_low, self.spec.act_high)
        if self.action_scaling:
            a = self.env_low + 0.5 * (a + 1.0) * (self.env_high - self.env_low)
        return a.astype(self._env.action_space.dtype)

    def _obs(self, obs) -> np.ndarray:
        return np.asarray(obs, np.float32).reshape(-1)

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict]:
        obs, info = self._env.reset(seed=seed)
        return self._obs(obs), dict(info)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self._env.step(self.to_env_action(action))
        terminated = bool(terminated)
        # the contract reports an episode end once: a terminal step at the time limit is a termination
        return self._obs(obs), float(reward), terminated, bool(truncated) and not terminated, dict(info)

    def close(self) -> None:
        self._env.close()


__all__ = ["GymEnv", "default_obs_labels"]
