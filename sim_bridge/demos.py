"""``collect_demos``: right-angle planner demonstrations in random mazes, written as one HDF5 dataset.

Each trajectory: a new random layout with random start and goal (``RandomMazeEnv``), the BFS planner +
right-angle PD tracker (``sim_bridge.maze.planner``) from the start until the particle is within
``end_radius`` of the goal centre (success; the last step is marked terminal) or ``max_steps`` steps
(the last step is marked timeout). Trajectory i uses the seed ``SeedSequence([seed, i])``, so the data
is identical for any worker count. Defaults: ``params/collect_demos.yaml``.

    collect_demos --num-trajectories 300 --out data/demos.h5 --workers 2
    collect_demos --ros-args --params-file my.yaml -p num_trajectories:=85000
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import time
from dataclasses import asdict

import numpy as np

from skill_critic_ros import config
from skill_critic_ros.config import Param

NODE = "collect_demos"
SCHEMA = (
    Param("num_trajectories", int, "number of demonstration trajectories", 1, 10_000_000),
    Param("out", str, "output HDF5 file (written atomically)"),
    Param("seed", int, "base seed; trajectory i uses SeedSequence([seed, i])", 0, 2**31 - 1),
    Param("workers", int, "worker processes (the data does not depend on it)", 1, 64),
    Param("max_steps", int, "step limit of one trajectory", 10, 100_000),
    Param("end_radius", float, "a trajectory ends (success) this close to the goal centre (m)", 0.05, 1.0),
    Param("drop_failed", bool, "leave trajectories that did not reach the goal out of the file"),
    Param("progress", bool, "show a tqdm progress bar"),
    Param("goal_radius", float, "env reward radius around the goal (m)", 0.1, 5.0),
    Param("start_noise", float, "start position noise (uniform, m) and velocity noise (std, m/s)", 0.0, 0.4),
    Param("maze.min_size", int, "smallest random layout side, walls included (cells)", 5, 64),
    Param("maze.max_size", int, "largest random layout side, walls included (cells)", 5, 64),
    Param("maze.loop_prob", float, "probability to open a wall between two corridors (loops)", 0.0, 1.0),
    Param("maze.open_prob", float, "probability to clear any other interior wall cell", 0.0, 1.0),
    Param("maze.min_start_goal_dist", int, "minimum grid moves between start and goal", 1, 1000),
    Param("tracker.max_speed", float, "cruise speed along a leg (m/s)", 0.1, 5.0),
    Param("tracker.kp", float, "desired speed per metre to the leg end (1/s)", 0.1, 50.0),
    Param("tracker.lateral_kp", float, "desired cross speed per metre off the leg line (1/s)", 0.0, 50.0),
    Param("tracker.kv", float, "action per m/s of velocity error", 0.01, 4.0),
    Param("tracker.switch_dist", float, "start the next leg this close to the corner (m)", 0.01, 0.5),
    Param("tracker.action_noise", float, "std of Gaussian action noise", 0.0, 1.0),
)

# plain flags -> parameter names (the same values as --ros-args -p / --set)
FLAGS = {"--num-trajectories": "num_trajectories", "--out": "out", "--seed": "seed", "--workers": "workers",
         "--max-steps": "max_steps", "--action-noise": "tracker.action_noise"}


def episode_seed(seed: int, index: int) -> int:
    """Seed of trajectory ``index`` (independent of the worker that runs it)."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1, dtype=np.uint32)[0])


def _configs(p: dict):
    from sim_bridge.maze.layout import RandomMazeConfig
    from sim_bridge.maze.planner import TrackerConfig

    maze = RandomMazeConfig(**{k.split(".", 1)[1]: v for k, v in p.items() if k.startswith("maze.")})
    tracker = TrackerConfig(**{k.split(".", 1)[1]: v for k, v in p.items() if k.startswith("tracker.")})
    return maze, tracker


class _Worker:
    """Env + tracker of one process; ``run(index)`` makes trajectory ``index``."""

    def __init__(self, p: dict) -> None:
        from sim_bridge.maze.env import RandomMazeEnv
        from sim_bridge.maze.planner import RightAngleTracker

        maze, tracker = _configs(p)
        self.p = p
        self.env = RandomMazeEnv(goal_radius=p["goal_radius"], start_noise=p["start_noise"],
                                 max_episode_steps=p["max_steps"], maze=maze)
        self.tracker = RightAngleTracker(tracker)

    def run(self, index: int) -> dict:
        from sim_bridge.maze.planner import run_planner_episode

        ep = run_planner_episode(self.env, self.tracker, episode_seed(self.p["seed"], index),
                                 self.p["max_steps"], self.p["end_radius"])
        ep.pop("final_obs")
        return ep


_WORKER: _Worker | None = None


def _init_worker(p: dict) -> None:
    global _WORKER
    _WORKER = _Worker(p)


def _run_in_worker(index: int) -> dict:
    return _WORKER.run(index)


def collect(p: dict):
    """Yield the trajectories 0..num_trajectories-1 in order (in parallel when workers > 1)."""
    n, workers = p["num_trajectories"], min(p["workers"], p["num_trajectories"])
    if workers == 1:
        w = _Worker(p)
        for i in range(n):
            yield w.run(i)
        return
    ctx = mp.get_context("spawn")  # no inherited state (threads, rclpy) from the parent
    with ctx.Pool(workers, initializer=_init_worker, initargs=(p,)) as pool:
        yield from pool.imap(_run_in_worker, range(n), chunksize=max(1, min(32, n // (8 * workers))))


def dataset_meta(p: dict) -> dict:
    from sim_bridge.maze.env import ENV_VERSION, RandomMazeEnv
    from sim_bridge.maze.layout import GENERATOR_VERSION

    maze, tracker = _configs(p)
    spec = RandomMazeEnv(maze=maze).spec
    return {
        "env_name": spec.name, "env_version": ENV_VERSION, "obs_labels": list(spec.obs_labels),
        "agent_centric": list(spec.agent_centric), "act_dim": spec.act_dim, "planner": tracker.describe(),
        "seed": p["seed"], "maze": asdict(maze), "end_radius": p["end_radius"], "goal_radius": p["goal_radius"],
        "start_noise": p["start_noise"], "max_steps": p["max_steps"], "drop_failed": p["drop_failed"],
        "layout_generator": f"sim_bridge.maze.layout.random_layout(layout_seed, RandomMazeConfig(**maze)) "
                            f"v{GENERATOR_VERSION}",
        "layout_generator_version": GENERATOR_VERSION,
    }


def parse_args(argv: list[str] | None) -> dict:
    argv = list(sys.argv[1:] if argv is None else argv)
    files, overrides, rest = config.parse_ros_args(argv)
    ap = argparse.ArgumentParser(prog=NODE, description=__doc__.split("\n\n")[0])
    for flag, name in FLAGS.items():
        typ = next(q.type for q in SCHEMA if q.name == name)
        ap.add_argument(flag, dest=name.replace(".", "__"), type=typ, default=None, help=f"sets '{name}'")
    ap.add_argument("--no-progress", action="store_true", help="sets 'progress' to false")
    ns = ap.parse_args(rest)
    for flag, name in FLAGS.items():
        v = getattr(ns, name.replace(".", "__"))
        if v is not None:
            overrides[name] = v
    if ns.no_progress:
        overrides["progress"] = False
    p = config.resolve(NODE, SCHEMA, files, overrides)
    if p["maze.min_size"] > p["maze.max_size"]:
        raise config.ParamError(f"parameter '{NODE}.maze.min_size' = {p['maze.min_size']}: must be <= "
                                f"maze.max_size ({p['maze.max_size']})")
    return p


def main(argv: list[str] | None = None) -> int:
    from sim_bridge.dataset import DatasetWriter

    try:
        p = parse_args(argv)
    except config.ParamError as e:
        print(f"{NODE}: {e}", file=sys.stderr)
        return 2
    n = p["num_trajectories"]
    t0 = time.perf_counter()
    kept = successes = steps = 0
    bar = None
    if p["progress"]:
        from tqdm import tqdm

        bar = tqdm(total=n, unit="traj", desc=NODE, dynamic_ncols=True)
    with DatasetWriter(p["out"], dataset_meta(p)) as writer:
        for ep in collect(p):
            successes += ep["success"]
            if ep["success"] or not p["drop_failed"]:
                writer.add(ep)
                kept += 1
                steps += len(ep["actions"])
            if bar is not None:
                bar.update(1)
                bar.set_postfix(success=f"{successes / bar.n:.3f}", steps=steps, refresh=False)
    if bar is not None:
        bar.close()
    dt = time.perf_counter() - t0
    print(f"{NODE}: wrote {p['out']}: {kept} trajectories ({n - kept} failed dropped), {steps} steps, "
          f"{n / dt:.1f} trajectories/s, {steps / dt:.0f} steps/s, success rate {successes / n:.4f} "
          f"over {n} ({p['workers']} workers, {dt:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
