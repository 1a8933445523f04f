"""Small fixtures for the Stage 2 tests: a toy point-mass env, a tiny skill model and a tiny config."""
from __future__ import annotations

import numpy as np
import torch

from sim_bridge.env_api import EnvSpec
from skill_critic_ros.core.algo import AlgoConfig
from skill_critic_ros.core.skills import SkillModel, SkillModelConfig

OBS_LABELS = ("pos_x", "pos_y", "vel_x", "vel_y", "goal_dx", "goal_dy")


def toy_spec(max_episode_steps: int = 30) -> EnvSpec:
    return EnvSpec(
        name="toy_point",
        version="1",
        obs_labels=OBS_LABELS,
        obs_low=np.array([-2, -2, -1, -1, -4, -4], np.float32),
        obs_high=np.array([2, 2, 1, 1, 4, 4], np.float32),
        act_low=-np.ones(2, np.float32),
        act_high=np.ones(2, np.float32),
        max_episode_steps=max_episode_steps,
        agent_centric=("vel_x", "vel_y", "goal_dx", "goal_dy"),
    )


class ToyPointEnv:
    """Deterministic 2-D point mass: reward 1 within 0.5 of the goal; optional termination at the goal."""

    def __init__(self, max_episode_steps: int = 30, terminate_at_goal: bool = False) -> None:
        self.spec = toy_spec(max_episode_steps)
        self.terminate_at_goal = terminate_at_goal
        self._rng = np.random.default_rng(0)
        self._goal = np.array([1.0, 1.0])
        self._t = 0

    def _obs(self) -> np.ndarray:
        return np.concatenate([self._pos, self._vel, self._goal - self._pos]).astype(np.float32)

    def reset(self, seed: int | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._pos = self._rng.uniform(-1.5, 0.0, size=2)
        self._vel = np.zeros(2)
        self._t = 0
        return self._obs(), {}

    def step(self, action):
        a = np.clip(np.asarray(action, np.float64), -1, 1)
        self._vel = np.clip(0.8 * self._vel + 0.2 * a, -1, 1)
        self._pos = np.clip(self._pos + 0.1 * self._vel, -2, 2)
        self._t += 1
        at_goal = float(np.linalg.norm(self._pos - self._goal)) < 0.5
        terminated = self.terminate_at_goal and at_goal
        truncated = self._t >= self.spec.max_episode_steps and not terminated
        return self._obs(), float(at_goal), terminated, truncated, {"success": at_goal}

    def close(self) -> None:
        pass


def tiny_skill_model(spec: EnvSpec | None = None, H: int = 4, nz: int = 3, seed: int = 0) -> SkillModel:
    """A randomly initialised SkillModel with small networks (decoder and prior read agent-centric obs)."""
    spec = spec or toy_spec()
    torch.manual_seed(seed)
    cfg = SkillModelConfig.from_spec(
        spec, H=H, nz=nz, encoder_hidden=16, decoder_hidden=(32, 32), prior_hidden=(32, 32), log_sigma_a=-3.0
    )
    return SkillModel(cfg).eval()


def tiny_cfg(algo: str = "skill_critic", **overrides) -> AlgoConfig:
    """A config with small networks and buffers, updates from the first steps on."""
    kw = dict(
        algo=algo,
        task="toy",
        total_steps=200,
        hl_warmup_steps=40,
        learning_starts=8,
        hl_updates_per_skill=1.0,
        ll_updates_per_step=0.5,
        batch_size_hl=16,
        batch_size_ll=16,
        replay_size_hl=500,
        replay_size_ll=2000,
        critic_hidden=[32, 32],
        actor_hidden=[32, 32],
        delta_a=5.0,
        bc_steps=20,
        eval_interval=100,
        eval_episodes=1,
        checkpoint_interval=0,
        log_interval=50,
        progress_interval_s=0.0,
        tensorboard=False,
    )
    kw.update(overrides)
    return AlgoConfig.resolve(overrides=kw)  # params/trainer.yaml defaults for everything else


def random_ll_batch(B: int, spec: EnvSpec, nz: int, H: int, seed: int = 0) -> dict[str, torch.Tensor]:
    g = np.random.default_rng(seed)
    lo, hi = spec.obs_low, spec.obs_high
    return {
        "obs": torch.from_numpy(g.uniform(lo, hi, (B, spec.obs_dim)).astype(np.float32)),
        "z": torch.from_numpy(g.uniform(-1, 1, (B, nz)).astype(np.float32)),
        "k": torch.from_numpy(np.arange(B) % H),
        "action": torch.from_numpy(g.uniform(-1, 1, (B, spec.act_dim)).astype(np.float32)),
        "reward": torch.from_numpy(g.integers(0, 2, B).astype(np.float32)),
        "next_obs": torch.from_numpy(g.uniform(lo, hi, (B, spec.obs_dim)).astype(np.float32)),
        "terminated": torch.zeros(B),
    }


def assert_same_state(a, b, path="state"):
    """Recursive bitwise equality of two (nested) state dicts."""
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype and a.shape == b.shape, path
        assert torch.equal(a, b), f"{path}: {int((a != b).sum())} of {a.numel()} values differ"
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), (path, sorted(set(a) ^ set(b)))
        for k in a:
            assert_same_state(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same_state(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and np.isnan(a):
        assert np.isnan(b), path
    else:
        assert a == b, (path, a, b)
