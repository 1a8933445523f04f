"""MuJoCo point-maze environments implementing the Env protocol of ``sim_bridge.env_api`` (ROS-free).

Observation (float32, 20 values, see docs/ARCHITECTURE.md): ``pos_x, pos_y`` (world metres),
``vel_x, vel_y`` (m/s, clipped to +-5), ``range_00 .. range_15`` (rangefinders, ray i at i * 22.5 deg
from +x counter-clockwise, capped at ``range_max``; a ray that sees nothing reads ``range_max``).
Agent-centric features (generalise across layouts): velocity and ranges.

Step (one MuJoCo step per env step, as D4RL maze2d's frame_skip 1): the state after the previous step
already has its position-dependent quantities (contacts, rangefinders) computed by ``mj_step1``; the env
sets the controls, runs ``mj_step2`` (forces, Euler integration), clips the velocity to +-5 (D4RL does
this through set_state) and runs ``mj_step1`` on the new state, which is exactly ``mj_step`` with the
observation read at the new state, at the cost of one collision pass per step.

Reward ("sparse"): +1 for every step that ends within ``goal_radius`` of the goal cell centre, else 0;
("dense"): exp(-distance), as D4RL. No termination unless ``terminate_at_goal``; truncation after
``max_episode_steps`` steps.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from sim_bridge.env_api import EnvSpec
from sim_bridge.maze.layout import Layout, RandomMazeConfig, random_layout
from sim_bridge.maze.mjcf import N_RAYS, maze_mjcf

ENV_VERSION = "pointmaze-1"  # bump when dynamics or observation change
VEL_MAX = 5.0
OBS_LABELS = ("pos_x", "pos_y", "vel_x", "vel_y") + tuple(f"range_{i:02d}" for i in range(N_RAYS))
AGENT_CENTRIC = OBS_LABELS[2:]
REWARD_TYPES = ("sparse", "dense")


def maze_spec(name: str, extent_low, extent_high, max_episode_steps: int, range_max: float) -> EnvSpec:
    """EnvSpec of a maze whose positions lie within [extent_low, extent_high] (world metres)."""
    low = np.concatenate([np.asarray(extent_low, np.float32), [-VEL_MAX, -VEL_MAX], np.zeros(N_RAYS)])
    high = np.concatenate([np.asarray(extent_high, np.float32), [VEL_MAX, VEL_MAX], np.full(N_RAYS, range_max)])
    return EnvSpec(name=name, version=ENV_VERSION, obs_labels=OBS_LABELS,
                   obs_low=low.astype(np.float32), obs_high=high.astype(np.float32),
                   act_low=np.full(2, -1.0, np.float32), act_high=np.full(2, 1.0, np.float32),
                   max_episode_steps=int(max_episode_steps), agent_centric=AGENT_CENTRIC)


class _MazeSim:
    """One compiled MuJoCo model of a layout and the per-step physics (no episode logic)."""

    def __init__(self, layout: Layout, range_max: float) -> None:
        self.layout = layout
        self.range_max = float(range_max)
        self.model = mujoco.MjModel.from_xml_string(maze_mjcf(layout, range_max))
        self.data = mujoco.MjData(self.model)
        self.goal_xy = layout.cell_to_xy(layout.goal)
        # MjData arrays are views on fixed buffers: keep them to save attribute look-ups per step.
        self._qpos, self._qvel = self.data.qpos, self.data.qvel
        self._ctrl, self._ranges = self.data.ctrl, self.data.sensordata

    def set_state(self, pos: np.ndarray, vel: np.ndarray) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self._qpos[:] = pos
        self._qvel[:] = np.clip(vel, -VEL_MAX, VEL_MAX)
        mujoco.mj_step1(self.model, self.data)

    def step(self, ctrl_x: float, ctrl_y: float) -> None:
        """One mj_step (as step2 of this state + step1 of the next) with the D4RL velocity clip."""
        self._ctrl[0] = ctrl_x
        self._ctrl[1] = ctrl_y
        mujoco.mj_step2(self.model, self.data)
        qvel = self._qvel
        if abs(qvel[0]) > VEL_MAX or abs(qvel[1]) > VEL_MAX:
            np.clip(qvel, -VEL_MAX, VEL_MAX, out=qvel)
        mujoco.mj_step1(self.model, self.data)

    def observe(self, out: np.ndarray) -> np.ndarray:
        """Fill ``out`` (float32, 20) with pos, vel, ranges of the current state."""
        out[0:2] = self._qpos
        out[2:4] = self._qvel
        ranges = out[4:]
        ranges[:] = self._ranges
        ranges[ranges < 0.0] = self.range_max  # a ray that hits nothing may read -1
        np.minimum(ranges, self.range_max, out=ranges)
        return out


class PointMazeEnv:
    """D4RL-style point mass in a fixed layout; see the module docstring for obs, reward and step.

    Besides the Env protocol: ``reset_to(pos, vel)`` starts an episode at an exact state, and
    ``layout``, ``goal_xy``, ``model``, ``data`` expose the maze to planners, plots and the node.
    """

    def __init__(self, layout: Layout, goal_radius: float = 1.0, max_episode_steps: int = 2000,
                 reward_type: str = "sparse", start_noise: float = 0.1, seed: int | None = None,
                 range_max: float = 4.0, terminate_at_goal: bool = False, name: str | None = None) -> None:
        _check_params(goal_radius, max_episode_steps, reward_type, start_noise, range_max)
        self.goal_radius = float(goal_radius)
        self.max_episode_steps = int(max_episode_steps)
        self.reward_type = reward_type
        self.start_noise = float(start_noise)
        self.range_max = float(range_max)
        self.terminate_at_goal = bool(terminate_at_goal)
        self._set_sim(_MazeSim(layout, range_max))
        lo, hi = layout.extent()
        self.spec = maze_spec(name or layout.name, lo, hi, max_episode_steps, range_max)
        self._rng = np.random.default_rng(seed)
        self._obs = np.zeros(len(OBS_LABELS), np.float32)
        self._t = 0
        self._needs_reset = True

    def _set_sim(self, sim: _MazeSim) -> None:
        self._sim = sim
        self._goal = (float(sim.goal_xy[0]), float(sim.goal_xy[1]))

    # --- properties used by planners, plots and the sim_bridge node ---------------------------------
    @property
    def layout(self) -> Layout:
        return self._sim.layout

    @property
    def goal_xy(self) -> np.ndarray:
        return self._sim.goal_xy.copy()

    @property
    def model(self) -> mujoco.MjModel:
        return self._sim.model

    @property
    def data(self) -> mujoco.MjData:
        return self._sim.data

    # --- Env protocol --------------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict]:
        """Start at the layout's start cell centre plus uniform(+-start_noise) position noise and
        N(0, start_noise) velocity noise (D4RL: 0.1). ``seed`` reseeds the env's generator."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        return self._reset_sim()

    def reset_to(self, pos, vel=(0.0, 0.0)) -> tuple[np.ndarray, dict]:
        """Start an episode at an exact world position and velocity (no noise); for tests and tools."""
        pos, vel = np.asarray(pos, np.float64), np.asarray(vel, np.float64)
        if pos.shape != (2,) or vel.shape != (2,) or not (np.isfinite(pos).all() and np.isfinite(vel).all()):
            raise ValueError(f"reset_to: pos and vel must be 2 finite numbers each, got {pos!r}, {vel!r}")
        if not self._sim.layout.is_free(self._sim.layout.xy_to_cell(pos)):
            raise ValueError(f"reset_to: position {pos.tolist()} is not in a free cell")
        return self._start(pos, vel)

    def _reset_sim(self) -> tuple[np.ndarray, dict]:
        start_xy = self._sim.layout.cell_to_xy(self._sim.layout.start)
        pos = start_xy + self._rng.uniform(-self.start_noise, self.start_noise, size=2)
        vel = self._rng.standard_normal(2) * self.start_noise
        return self._start(pos, vel)

    def _start(self, pos: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, dict]:
        self._sim.set_state(pos, vel)
        self._t = 0
        self._needs_reset = False
        obs = self._sim.observe(self._obs).copy()
        return obs, self._info(obs)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._needs_reset:
            raise RuntimeError("step() called before reset() or after the episode ended")
        try:
            if len(action) != 2:
                raise TypeError
            ax, ay = float(action[0]), float(action[1])
        except (TypeError, ValueError):
            raise ValueError(f"action must be 2 finite numbers, got {action!r}") from None
        if not (math.isfinite(ax) and math.isfinite(ay)):
            raise ValueError(f"action must be 2 finite numbers, got {action!r}")
        self._sim.step(-1.0 if ax < -1.0 else 1.0 if ax > 1.0 else ax,
                       -1.0 if ay < -1.0 else 1.0 if ay > 1.0 else ay)
        self._t += 1
        obs = self._sim.observe(self._obs).copy()
        gx, gy = self._goal
        dist = math.hypot(float(obs[0]) - gx, float(obs[1]) - gy)
        at_goal = dist <= self.goal_radius
        if self.reward_type == "sparse":
            reward = 1.0 if at_goal else 0.0
        else:
            reward = math.exp(-dist)
        terminated = self.terminate_at_goal and at_goal
        truncated = self._t >= self.max_episode_steps and not terminated
        if terminated or truncated:
            self._needs_reset = True
        return obs, reward, terminated, truncated, self._info(obs, dist)

    def close(self) -> None:
        self._needs_reset = True

    def _info(self, obs: np.ndarray, dist: float | None = None) -> dict:
        layout = self._sim.layout
        if dist is None:
            dist = math.hypot(float(obs[0]) - self._goal[0], float(obs[1]) - self._goal[1])
        return {
            "cell": layout.xy_to_cell(obs[:2]),
            "goal_cell": layout.goal,
            "success": dist <= self.goal_radius,
            "goal_distance": dist,
            "layout_seed": -1,
            "t": self._t,
        }


class RandomMazeEnv(PointMazeEnv):
    """Task 'random_maze': every ``reset(seed)`` draws a new random layout with random start and goal.

    The layout seed is drawn from the env's generator (so ``reset(seed)`` fixes layout, start noise and
    all), or given explicitly with ``reset_to_layout(layout_seed)``. Positions are bounded by the largest
    layout the generator makes, so the spec is the same for every episode.
    """

    def __init__(self, goal_radius: float = 1.0, max_episode_steps: int = 2000, reward_type: str = "sparse",
                 start_noise: float = 0.1, seed: int | None = None, range_max: float = 4.0,
                 terminate_at_goal: bool = False, maze: RandomMazeConfig = RandomMazeConfig()) -> None:
        self.maze_cfg = maze
        self._layout_seed = -1
        placeholder = random_layout(0, maze)  # replaced by the first reset()
        super().__init__(placeholder, goal_radius, max_episode_steps, reward_type, start_noise, seed, range_max,
                         terminate_at_goal, name="random_maze")
        n = maze.max_size
        self.spec = maze_spec("random_maze", (-0.5, -0.5), (n - 0.5, n - 0.5), max_episode_steps, range_max)

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        return self.reset_to_layout(int(self._rng.integers(2**31)))

    def reset_to_layout(self, layout_seed: int) -> tuple[np.ndarray, dict]:
        """Reset into ``random_layout(layout_seed)`` (start noise from the env's generator)."""
        self._layout_seed = int(layout_seed)
        self._set_sim(_MazeSim(random_layout(self._layout_seed, self.maze_cfg), self.range_max))
        return self._reset_sim()

    def _info(self, obs: np.ndarray, dist: float | None = None) -> dict:
        info = super()._info(obs, dist)
        info["layout_seed"] = self._layout_seed
        return info


def _check_params(goal_radius, max_episode_steps, reward_type, start_noise, range_max) -> None:
    if not (np.isfinite(goal_radius) and goal_radius > 0):
        raise ValueError(f"goal_radius must be > 0, got {goal_radius!r}")
    if int(max_episode_steps) != max_episode_steps or max_episode_steps < 1:
        raise ValueError(f"max_episode_steps must be an integer >= 1, got {max_episode_steps!r}")
    if reward_type not in REWARD_TYPES:
        raise ValueError(f"reward_type must be one of {REWARD_TYPES}, got {reward_type!r}")
    if not (np.isfinite(start_noise) and 0.0 <= start_noise <= 0.4):
        raise ValueError(f"start_noise must be in [0, 0.4] (stays inside the start cell), got {start_noise!r}")
    if not (np.isfinite(range_max) and range_max > 0):
        raise ValueError(f"range_max must be > 0, got {range_max!r}")
