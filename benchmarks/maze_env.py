"""Speed of the maze env: raw MuJoCo steps, env.step (Python included) and planner demonstrations.

    .venv/bin/python benchmarks/maze_env.py [--steps 20000]

Prints one table; numbers depend on the machine and its load (no assertion here, see tests/ for
behaviour).
"""
from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from sim_bridge import make_env
from sim_bridge.maze.env import RandomMazeEnv
from sim_bridge.maze.planner import RightAngleTracker, run_planner_episode


def rate(fn, n: int, repeats: int = 3) -> float:
    """Best of ``repeats`` runs (the machine may be shared)."""
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        fn(n)
        best = min(best, time.perf_counter() - t)
    return n / best


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--episodes", type=int, default=100)
    args = ap.parse_args(argv)
    rows = []
    for task in ("diagonal_maze", "curvy_tunnel", "random_maze"):
        env = make_env(task, max_episode_steps=10**9)
        env.reset(seed=0)
        m, d = env.model, env.data
        a = np.array([0.3, -0.2], np.float32)

        def raw(n):
            for _ in range(n):
                mujoco.mj_step(m, d)

        def env_steps(n):
            for _ in range(n):
                env.step(a)

        rows.append((task, m.ngeom, rate(raw, args.steps), rate(env_steps, args.steps)))
    print(f"{'task':<15} {'geoms':>6} {'mj_step/s':>11} {'env.step/s':>11}")
    for task, ngeom, r_raw, r_env in rows:
        print(f"{task:<15} {ngeom:>6} {r_raw:>11.0f} {r_env:>11.0f}")
    env, tracker = RandomMazeEnv(max_episode_steps=1500), RightAngleTracker()
    t, steps, ok = time.perf_counter(), 0, 0
    for s in range(args.episodes):
        ep = run_planner_episode(env, tracker, s, 1500, 0.3)
        steps += len(ep["actions"])
        ok += ep["success"]
    dt = time.perf_counter() - t
    print(f"planner demos (1 process): {args.episodes / dt:.1f} trajectories/s, {steps / dt:.0f} steps/s, "
          f"success {ok}/{args.episodes}")


if __name__ == "__main__":
    main()
