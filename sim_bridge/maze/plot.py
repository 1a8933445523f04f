"""Top-down PNG of a maze layout with trajectories on it (paper Fig. 4 right: diagonal vs right-angle).

    python -m sim_bridge.maze.plot diagonal_maze --planner --out runs/diagonal_planner.png
    python -m sim_bridge.maze.plot curvy_tunnel --npz rollout.npz --out tunnel.png   # arrays (T, >=2)
    python -m sim_bridge.maze.plot --dataset data/demos.h5 --episode 3 --out demo3.png

From code: ``plot_layout(layout, [xy_1, xy_2], ["SPiRL", "Skill-Critic"], "out.png")``.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from sim_bridge.maze.layout import Layout


def plot_layout(layout: Layout, trajectories: Sequence[np.ndarray] = (), labels: Sequence[str] | None = None,
                path: str | os.PathLike = "maze.png", goal_radius: float = 1.0, title: str | None = None,
                dpi: int = 120, colours: Sequence[str] | None = None) -> Path:
    """Draw walls, start, goal (with its reward radius) and trajectories ((T, 2) world xy) to a PNG;
    ``colours``: one matplotlib colour per trajectory (default: the colour cycle from its second entry)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    labels = list(labels) if labels is not None else [f"trajectory {i}" for i in range(len(trajectories))]
    if len(labels) != len(trajectories):
        raise ValueError(f"plot_layout: {len(trajectories)} trajectories but {len(labels)} labels")
    scale = 0.36
    fig, ax = plt.subplots(figsize=(max(4.0, layout.n_cols * scale + 1.8), max(4.0, layout.n_rows * scale + 0.6)))
    lo, hi = layout.extent()
    # walls: row 0 is the top line (largest y), so draw the grid with origin "upper"
    ax.imshow(layout.walls, cmap="Greys", vmin=0, vmax=1.6, origin="upper", interpolation="nearest",
              extent=(lo[0], hi[0], lo[1], hi[1]))
    sx, sy = layout.cell_to_xy(layout.start)
    gx, gy = layout.cell_to_xy(layout.goal)
    ax.add_patch(Circle((gx, gy), goal_radius, color="tab:green", alpha=0.25, lw=0))
    if colours is None:
        cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        colours = [cycle[(i + 1) % len(cycle)] for i in range(len(trajectories))]
    if len(colours) != len(trajectories):
        raise ValueError(f"plot_layout: {len(trajectories)} trajectories but {len(colours)} colours")
    for i, (xy, lab, c) in enumerate(zip(trajectories, labels, colours)):
        xy = np.asarray(xy, float)
        if xy.ndim != 2 or xy.shape[1] < 2:
            raise ValueError(f"plot_layout: trajectory {i} must be (T, 2), got shape {xy.shape}")
        ax.plot(xy[:, 0], xy[:, 1], "-", color=c, lw=1.6, label=f"{lab} ({len(xy)} steps)")
        ax.plot(xy[-1, 0], xy[-1, 1], "o", color=c, ms=4)
    ax.plot(sx, sy, marker="s", color="tab:blue", ms=9, ls="none", label="start")
    ax.plot(gx, gy, marker="*", color="tab:green", ms=14, ls="none", label=f"goal (r = {goal_radius:g} m)")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or layout.name)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return path


def planner_trajectory(layout: Layout, seed: int = 0, max_steps: int = 2000) -> np.ndarray:
    """World xy of the right-angle demonstration controller from start to goal in ``layout``."""
    from sim_bridge.maze.env import PointMazeEnv
    from sim_bridge.maze.planner import RightAngleTracker, run_planner_episode

    env = PointMazeEnv(layout, max_episode_steps=max_steps)
    ep = run_planner_episode(env, RightAngleTracker(), seed, max_steps, end_radius=0.3)
    return np.vstack([ep["observations"][:, :2], ep["final_obs"][None, :2]])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim_bridge.maze.plot", description=__doc__.split("\n\n")[0])
    ap.add_argument("task", nargs="?", help="layout name (diagonal_maze, curvy_tunnel) or layout .txt path")
    ap.add_argument("--dataset", help="demonstration HDF5 file; draws --episode on its own layout")
    ap.add_argument("--episode", type=int, nargs="+", default=[0], help="dataset episode indices")
    ap.add_argument("--npz", nargs="+", default=[], help="npz files; each array (T, >=2) is a trajectory")
    ap.add_argument("--planner", action="store_true", help="add the right-angle planner's trajectory")
    ap.add_argument("--goal-radius", type=float, default=1.0)
    ap.add_argument("--out", required=True, help="output PNG path")
    args = ap.parse_args(argv)

    trajs, labels = [], []
    layout = None
    if args.dataset:
        from sim_bridge.dataset import load_dataset
        from sim_bridge.maze.layout import GENERATOR_VERSION, RandomMazeConfig, random_layout

        ds = load_dataset(args.dataset)
        version = ds.meta.get("layout_generator_version", GENERATOR_VERSION)
        if version != GENERATOR_VERSION and not args.task:
            print(f"plot: {args.dataset} was made with layout generator v{version}, this code has "
                  f"v{GENERATOR_VERSION}: its layout seeds give other layouts; pass the layout", file=sys.stderr)
            return 2
        seeds = {int(ds.layout_seeds[i]) for i in args.episode}
        if len(seeds) != 1 and not args.task:
            print("plot: the episodes lie in different random layouts; pass one --episode", file=sys.stderr)
            return 2
        if not args.task:
            layout = random_layout(seeds.pop(), RandomMazeConfig(**ds.meta["maze"]))
        for i in args.episode:
            trajs.append(ds.episode(i)["observations"][:, :2])
            labels.append(f"demo {i}")
    if args.task:
        from sim_bridge.maze.layout import builtin_layout, builtin_layout_names, load_layout

        layout = builtin_layout(args.task) if args.task in builtin_layout_names() else load_layout(args.task)
    if layout is None:
        ap.error("give a task (layout) or --dataset")
    for f in args.npz:
        with np.load(f) as z:
            for k in z.files:
                trajs.append(np.asarray(z[k])[:, :2])
                labels.append(f"{Path(f).stem}:{k}")
    if args.planner:
        trajs.append(planner_trajectory(layout))
        labels.append("right-angle planner")
    out = plot_layout(layout, trajs, labels, args.out, goal_radius=args.goal_radius)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
