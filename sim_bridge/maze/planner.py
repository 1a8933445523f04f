"""Demonstration controller: grid planner (BFS) + right-angle PD waypoint tracker (paper Sec. IV-A).

The demonstrations of the paper come from SPiRL's maze planner: a shortest grid path with waypoints at
cell centres, followed by a PD controller that moves only up, down, left or right. Here:

1. ``plan_waypoints``: BFS shortest 4-connected path from the current cell to the goal cell; the cell
   centres where the path turns (plus the goal) are the waypoints, so every leg is axis-aligned.
2. ``RightAngleTracker``: on each leg the controller drives along the leg's axis toward the leg's end
   with a velocity command ``v_des = clip(kp * along_error, +-max_speed)`` and holds the cross axis on the
   leg's centre line with ``v_des = clip(lateral_kp * cross_error, +-max_speed)``; the action is the PD
   law ``a = kv * (v_des - v)`` (P on position through v_des, D on velocity), plus Gaussian action noise
   of std ``action_noise``, clipped to [-1, 1]. The next leg starts when the particle is within
   ``switch_dist`` of the leg's end along its axis. The tracker replans from the current cell if the
   particle leaves the planned path (e.g. pushed off by noise).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_bridge.maze.layout import Cell, Layout, shortest_path


@dataclass(frozen=True)
class TrackerConfig:
    """Gains and limits of the right-angle waypoint tracker (units: m, s, ctrl in [-1, 1])."""

    max_speed: float = 3.0      # m/s, cruise speed along a leg
    kp: float = 6.0             # 1/s, desired speed per metre of remaining distance along the leg
    lateral_kp: float = 6.0     # 1/s, desired cross speed per metre off the leg's centre line
    kv: float = 1.0             # ctrl per (m/s) of velocity error (1 ctrl = 100 N on 4.19 kg)
    switch_dist: float = 0.3    # m, start the next leg this close to the corner (along the leg)
    action_noise: float = 0.1   # std of Gaussian noise added to every action component

    def __post_init__(self) -> None:
        for name, lo, hi in (("max_speed", 0.1, 5.0), ("kp", 0.1, 50.0), ("lateral_kp", 0.0, 50.0),
                             ("kv", 0.01, 4.0), ("switch_dist", 0.01, 0.5), ("action_noise", 0.0, 1.0)):
            v = getattr(self, name)
            if not lo <= v <= hi:
                raise ValueError(f"TrackerConfig.{name} = {v!r}: allowed [{lo}, {hi}]")

    def describe(self) -> str:
        return (f"BFS grid shortest path, waypoints at turning cell centres; right-angle PD tracker "
                f"(max_speed={self.max_speed}, kp={self.kp}, lateral_kp={self.lateral_kp}, kv={self.kv}, "
                f"switch_dist={self.switch_dist}, action_noise={self.action_noise})")


def compress_path(path: list[Cell]) -> list[Cell]:
    """Keep the cells where an axis-aligned path turns, and its last cell (the first one is dropped)."""
    if len(path) < 2:
        return list(path)
    keep = []
    for i in range(1, len(path) - 1):
        d_in = (path[i][0] - path[i - 1][0], path[i][1] - path[i - 1][1])
        d_out = (path[i + 1][0] - path[i][0], path[i + 1][1] - path[i][1])
        if d_in != d_out:
            keep.append(path[i])
    keep.append(path[-1])
    return keep


def plan_waypoints(layout: Layout, start: Cell, goal: Cell) -> list[Cell]:
    """Turning cells of a BFS shortest path start -> goal, ending with the goal ([] if unreachable)."""
    return compress_path(shortest_path(layout.walls, start, goal))


class RightAngleTracker:
    """Follows the planned legs; call ``reset(layout, pos)`` per episode, then ``act(obs)`` per step."""

    def __init__(self, cfg: TrackerConfig = TrackerConfig(), seed: int | None = None) -> None:
        self.cfg = cfg
        self._rng = np.random.default_rng(seed)
        self._layout: Layout | None = None
        self._legs: list[np.ndarray] = []   # world xy of leg ends
        self._cells: set[Cell] = set()      # cells of the current plan (to detect leaving it)
        self._leg = 0
        self._prev = np.zeros(2)            # start point of the current leg
        self.replans = 0

    def reset(self, layout: Layout, pos: np.ndarray, seed: int | list[int] | None = None) -> None:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._layout = layout
        self.replans = 0
        self._plan(np.asarray(pos, float))

    def _plan(self, pos: np.ndarray) -> None:
        layout = self._layout
        here = layout.xy_to_cell(pos)
        if not layout.is_free(here):  # rounding can land in a wall cell when touching it
            here = min(layout.free_cells(), key=lambda c: float(np.sum((layout.cell_to_xy(c) - pos) ** 2)))
        path = shortest_path(layout.walls, here, layout.goal)
        self._cells = set(path)
        self._legs = [layout.cell_to_xy(c) for c in compress_path(path)] or [layout.cell_to_xy(here)]
        self._leg = 0
        self._prev = layout.cell_to_xy(here)

    @property
    def waypoints(self) -> list[np.ndarray]:
        return [w.copy() for w in self._legs]

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Action for observation ``obs`` (pos = obs[0:2], vel = obs[2:4])."""
        if self._layout is None:
            raise RuntimeError("RightAngleTracker.act() before reset()")
        pos = np.asarray(obs[0:2], float)
        vel = np.asarray(obs[2:4], float)
        if self._layout.xy_to_cell(pos) not in self._cells:
            self.replans += 1
            self._plan(pos)
        v_des = self._desired_velocity(pos)
        a = self.cfg.kv * (v_des - vel)
        if self.cfg.action_noise > 0:
            a = a + self._rng.normal(0.0, self.cfg.action_noise, size=2)
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def _desired_velocity(self, pos: np.ndarray) -> np.ndarray:
        cfg = self.cfg
        while True:
            end = self._legs[self._leg]
            axis = 0 if abs(end[0] - self._prev[0]) >= abs(end[1] - self._prev[1]) else 1
            along = end[axis] - pos[axis]
            last = self._leg == len(self._legs) - 1
            if last or abs(along) > cfg.switch_dist:
                break
            self._prev = end
            self._leg += 1
        cross = 1 - axis
        v = np.zeros(2)
        v[axis] = np.clip(cfg.kp * along, -cfg.max_speed, cfg.max_speed)
        v[cross] = np.clip(cfg.lateral_kp * (end[cross] - pos[cross]), -cfg.max_speed, cfg.max_speed)
        return v


def run_planner_episode(env, tracker: RightAngleTracker, seed: int, max_steps: int,
                        end_radius: float) -> dict:
    """Roll the tracker in ``env`` from ``env.reset(seed)`` until within ``end_radius`` of the goal
    centre (success) or ``max_steps`` steps; returns the episode arrays (observations are s_t)."""
    obs, info = env.reset(seed=seed)
    tracker.reset(env.layout, obs[:2], seed=[seed, 1])  # independent of the start-noise stream
    goal = env.goal_xy
    obs_l, act_l, rew_l = [], [], []
    success = False
    for _ in range(max_steps):
        a = tracker.act(obs)
        obs_l.append(obs)
        act_l.append(a)
        obs, r, terminated, truncated, info = env.step(a)
        rew_l.append(r)
        if float(np.hypot(*(obs[:2] - goal))) <= end_radius:
            success = True
            break
        if terminated or truncated:
            break
    n = len(act_l)
    return {
        "observations": np.asarray(obs_l, np.float32),
        "actions": np.asarray(act_l, np.float32),
        "rewards": np.asarray(rew_l, np.float32),
        "terminals": np.eye(1, n, n - 1, dtype=bool)[0] if success else np.zeros(n, bool),
        "timeouts": np.zeros(n, bool) if success else np.eye(1, n, n - 1, dtype=bool)[0],
        "success": success,
        "layout_seed": int(info.get("layout_seed", -1)),
        "final_obs": np.asarray(obs, np.float32),
        "replans": tracker.replans,
    }
