"""Task registry: ``make_env(task, **overrides)`` builds any maze task by name or layout file path.

Tasks: the built-in layouts shipped in ``sim_bridge/maze/layouts/`` (``diagonal_maze``,
``curvy_tunnel``), ``random_maze`` (a new random layout per reset), a path to a layout ``.txt`` file, or
``gym:<id>``: a Gymnasium environment with a Box action space (sim_bridge.gym_env.GymEnv with its
defaults, the env the gym_bridge node serves; overrides: max_episode_steps).
``overrides`` are constructor parameters of the env (goal_radius, max_episode_steps, reward_type,
start_noise, seed, range_max, terminate_at_goal).
"""
from __future__ import annotations

import inspect
from pathlib import Path

from sim_bridge.env_api import Env
from sim_bridge.maze.env import PointMazeEnv, RandomMazeEnv
from sim_bridge.maze.layout import builtin_layout, builtin_layout_names, load_layout

RANDOM_MAZE = "random_maze"
GYM_PREFIX = "gym:"


def list_tasks() -> list[str]:
    """Registered task names (a layout file path is accepted by make_env as well)."""
    return builtin_layout_names() + [RANDOM_MAZE]


def make_env(task: str, **overrides) -> Env:
    """Build the env of ``task`` (registered name, layout file path or ``gym:<id>``) with constructor overrides."""
    if task.startswith(GYM_PREFIX):
        from sim_bridge.gym_env import GymEnv  # imports gymnasium only for gym tasks

        unknown = sorted(set(overrides) - {"max_episode_steps"})
        if unknown:
            raise TypeError(f"make_env({task!r}): unknown parameter(s) {unknown}; allowed: ['max_episode_steps']")
        return GymEnv(task[len(GYM_PREFIX):], **overrides)
    cls = RandomMazeEnv if task == RANDOM_MAZE else PointMazeEnv
    allowed = [p for p in inspect.signature(cls.__init__).parameters if p not in ("self", "layout", "name")]
    unknown = sorted(set(overrides) - set(allowed))
    if unknown:
        raise TypeError(f"make_env({task!r}): unknown parameter(s) {unknown}; allowed: {allowed}")
    if task == RANDOM_MAZE:
        return RandomMazeEnv(**overrides)
    if task in builtin_layout_names():
        return PointMazeEnv(builtin_layout(task), **overrides)
    path = Path(task)
    if path.suffix == ".txt" or path.is_file():
        if not path.is_file():
            raise FileNotFoundError(f"make_env: layout file {task!r} does not exist")
        return PointMazeEnv(load_layout(path), **overrides)
    raise KeyError(f"make_env: unknown task {task!r}; registered: {list_tasks()} (or a layout .txt path)")
