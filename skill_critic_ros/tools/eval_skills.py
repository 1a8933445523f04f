"""Evaluate a Stage 1 skill checkpoint: held-out reconstruction and prior rollouts in unseen mazes.

    python -m skill_critic_ros.tools.eval_skills --checkpoint C [--dataset D] [--episodes N] [--out DIR]
        [--episode-steps T] [--task TASK] [--params-file F] [--set name=value]

1. Reconstruction error on the validation EPISODES of the checkpoint's training run (all windows of the
   dataset if the dataset is not the one it was trained on): 0.5 * MSE between tanh(g(s, z, k)) and the
   demo actions, with z from a posterior sample (the training loss term) and from the posterior mean.
2. Rollouts in fresh random mazes whose layout seeds are disjoint from the dataset's, one maze per
   episode, the same mazes and starts for every policy:
     prior   -- every H steps z = squash_z(u), u ~ p(u | s) (learned skill prior); each step a = tanh(m)
     unit    -- the same, u ~ N(0, I) (skills without the prior)
     random  -- a ~ U[-1, 1]^2 every step
   With ``--task`` (a Stage 2 task: ``diagonal_maze``, ``curvy_tunnel`` or a layout ``.txt``) the
   rollouts run instead in that task's layout from its start (the task's start noise, one env seed per
   episode): what the HL sees at the start of its warm-up, where its policy is the skill prior.
   Metrics per episode: distinct grid cells visited; wall-contact fraction (steps whose smallest
   rangefinder reading is below the particle radius + ``contact_margin``: the rays start at the particle
   centre, so a reading of one radius means touching; with 16 rays the smallest reading overestimates
   the wall distance by at most 1/cos(11.25 deg) = 2 %); mean speed; goal reached.
   Default horizon and maze size are those of the Stage 2 tasks (2000-step episodes, sides 15-21
   cells). Short episodes in small mazes cap the coverage of any policy: the cells it can enter are
   bounded by its travel distance (about 1 cell per metre at the demonstrations' ~2.8 m/s), while
   random forces on this lightly damped point mass already drift at ~1.3 m/s. Goal metrics per
   episode (the task's sparse reward, goal radius 1 m): goal reached, return (steps within the radius),
   first step at the goal, closest distance to the goal.
3. ``trajectories_<j>.png``: the prior, unit and random trajectories drawn over a few of the mazes.
   With ``--task``: ``trajectories_<policy>.png`` (the first ``plot_episodes`` episodes and up to three
   that reached the goal, over the task's layout) and ``visits.png`` (per cell, the share of episodes
   that entered it, one panel per policy) and ``progress.png`` (the share of episodes that came within
   d grid steps of the goal, against d: how far along the route they get).

Writes ``eval.json`` (all numbers) and the PNGs to ``out``; prints the numbers as a table.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from skill_critic_ros import config
from skill_critic_ros.core.distributions import diag_gaussian_kl, sample_gaussian
from skill_critic_ros.core.io import CheckpointError
from skill_critic_ros.core.skills import SkillModel, load_skill_checkpoint
from skill_critic_ros.core.windows import WindowSampler

NODE_NAME = "eval_skills"
POLICIES = ("prior", "unit", "random")
SCHEMA: tuple[config.Param, ...] = (
    config.Param("checkpoint", str, "skill checkpoint written by pretrain"),
    config.Param("dataset", str, "demonstration file; '' = the one recorded in the checkpoint"),
    config.Param("episodes", int, "rollout episodes per policy", 1, 10000),
    config.Param("episode_steps", int, "steps per rollout episode", 1, 100000),
    config.Param("seed", int, "seed of layouts, starts and skill sampling", 0, 2**31 - 1),
    config.Param("out", str, "output directory; '' = <checkpoint dir>/eval"),
    config.Param("plot_episodes", int, "mazes drawn as trajectories_<j>.png (0 = no plot)", 0, 64),
    config.Param("maze_min_size", int, "smallest random maze side (cells, walls included); 0 = env default", 0, 64),
    config.Param("maze_max_size", int, "largest random maze side (cells, walls included); 0 = env default", 0, 64),
    config.Param("contact_margin", float, "wall contact when min range < particle radius + margin (m)", 0.0, 1.0),
    config.Param("task", str, "Stage 2 task of the rollouts: '' = unseen random mazes, else a built-in layout or a layout .txt"),
    config.Param("reconstruction", bool, "evaluate the held-out reconstruction (needs the dataset)"),
    config.Param("max_windows", int, "held-out windows for the reconstruction error", 1, 10**9),
    config.Param("num_threads", int, "torch CPU threads", 1, 256),
)


# ----------------------------------------------------------------------------------------------------
# 1. Held-out reconstruction
# ----------------------------------------------------------------------------------------------------
@torch.no_grad()
def heldout_reconstruction(model: SkillModel, dataset, episodes, max_windows: int, seed: int) -> dict:
    """0.5 * MSE of reconstructed windows (posterior sample and posterior mean) over held-out episodes."""
    sampler = WindowSampler(dataset, model.cfg.H, episodes, seed=seed)
    ids = np.sort(np.random.default_rng(seed).permutation(len(sampler))[:max_windows])
    gen = torch.Generator().manual_seed(seed)
    sums = {"rec_sample": 0.0, "rec_mean": 0.0, "kl_unit": 0.0}
    n = 0
    for i in range(0, len(ids), 1024):
        obs, act = sampler.gather(ids[i : i + 1024])
        mu, log_std = model.encode(act, obs)
        u = sample_gaussian(mu, log_std, gen)
        for key, lat in (("rec_sample", u), ("rec_mean", mu)):
            m = model.decode_window(obs, model.squash_z(lat))
            sums[key] += float(0.5 * ((torch.tanh(m) - act) ** 2).mean()) * obs.shape[0]
        zeros = torch.zeros_like(mu)
        sums["kl_unit"] += float(diag_gaussian_kl(mu, log_std, zeros, zeros).mean()) * obs.shape[0]
        n += obs.shape[0]
    out = {k: v / max(n, 1) for k, v in sums.items()}
    out["windows"] = n
    out["zero_action_rec"] = float(0.5 * (sampler.actions**2).mean())  # baseline: always predict a = 0
    return out


# ----------------------------------------------------------------------------------------------------
# 2. Rollouts
# ----------------------------------------------------------------------------------------------------
@dataclass
class EpisodeStats:
    contact_fraction: float
    mean_speed: float
    reached_goal: bool
    ret: float                    # sum of the env's rewards (sparse: steps within the goal radius)
    first_goal_step: int          # first step (0-based) ending within the goal radius; -1 = never
    min_goal_distance: float      # closest distance to the goal centre over the episode (m)
    visited: frozenset = field(repr=False)  # grid cells entered
    path: np.ndarray = field(repr=False)  # (T+1, 2) positions
    layout: object = field(repr=False, default=None)
    layout_seed: int = -1

    @property
    def cells(self) -> int:
        """Distinct grid cells visited."""
        return len(self.visited)


def random_maze_episodes(layout_seeds: list[int], episode_steps: int, seed: int, maze=None):
    """Factory of fresh envs for one episode per unseen random layout: () -> (envs, first obs, reset infos)."""
    from sim_bridge.registry import make_env

    kw = {} if maze is None else {"maze": maze}

    def make():
        envs = [make_env("random_maze", max_episode_steps=episode_steps, seed=seed + i, **kw)
                for i in range(len(layout_seeds))]
        first = [env.reset_to_layout(s) for env, s in zip(envs, layout_seeds)]
        return envs, np.stack([o for o, _ in first]), [info for _, info in first]

    return make


def task_episodes(task: str, episodes: int, episode_steps: int, seed: int):
    """Factory of fresh envs for ``episodes`` episodes of ``task`` from its start, env seeds seed+i."""
    from sim_bridge.registry import GYM_PREFIX, RANDOM_MAZE, make_env

    if task == RANDOM_MAZE or task.startswith(GYM_PREFIX):  # the plots and visit shares need one layout
        raise ValueError("not a task with one maze layout (give '' for unseen random mazes)")

    def make():
        envs = [make_env(task, max_episode_steps=episode_steps, seed=seed + i) for i in range(episodes)]
        first = [env.reset(seed=seed + i) for i, env in enumerate(envs)]
        return envs, np.stack([o for o, _ in first]), [info for _, info in first]

    make_env(task, max_episode_steps=episode_steps, seed=seed).close()  # an unknown task fails here, early
    return make


def maze_config(min_size: int, max_size: int):
    """RandomMazeConfig with the given side range (0 keeps the env default of that bound)."""
    from sim_bridge.maze.layout import RandomMazeConfig

    d = RandomMazeConfig()
    lo, hi = min_size or d.min_size, max_size or d.max_size
    if lo > hi:
        raise config.ParamError(f"parameters '{NODE_NAME}.maze_min_size' = {lo} > '{NODE_NAME}.maze_max_size' = {hi}")
    return RandomMazeConfig(min_size=lo, max_size=hi)


def eval_layout_seeds(n: int, seed: int, exclude: set[int]) -> list[int]:
    """``n`` distinct random-maze layout seeds not in ``exclude`` (the dataset's layouts)."""
    rng = np.random.default_rng(seed)
    out: list[int] = []
    while len(out) < n:
        s = int(rng.integers(2**31))
        if s not in exclude and s not in out:
            out.append(s)
    return out


@torch.no_grad()
def rollouts(policy: str, model: SkillModel, make_episodes, episode_steps: int, seed: int,
             contact_margin: float) -> list[EpisodeStats]:
    """Run the episodes of ``make_episodes()`` (fresh envs, see *_episodes) with ``policy`` (see module
    docstring), all envs in lockstep."""
    from sim_bridge.maze.mjcf import PARTICLE_RADIUS

    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r}; allowed: {POLICIES}")
    envs, obs, infos = make_episodes()
    n = len(envs)
    layouts = [env.layout for env in envs]
    ranges = np.array([i for i, lab in enumerate(envs[0].spec.obs_labels) if lab.startswith("range_")])
    cells = [{layouts[i].xy_to_cell(obs[i, :2])} for i in range(n)]
    paths = [[obs[i, :2].copy()] for i in range(n)]
    contacts = np.zeros(n)
    speed = np.zeros(n)
    reached = np.zeros(n, bool)
    ret = np.zeros(n)
    first = np.full(n, -1)
    closest = np.array([float(np.hypot(*(obs[i, :2] - env.goal_xy))) for i, env in enumerate(envs)])
    gen = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    H, nz = model.cfg.H, model.cfg.nz
    threshold = PARTICLE_RADIUS + contact_margin
    z = None
    for t in range(episode_steps):
        k = t % H
        if policy == "random":
            act = rng.uniform(-1.0, 1.0, size=(n, 2))
        else:
            o = torch.as_tensor(obs, dtype=torch.float32)
            if k == 0:
                if policy == "prior":
                    z = model.sample_prior_z(o, generator=gen)
                else:
                    z = model.squash_z(torch.randn((n, nz), generator=gen))
            act = model.action_mean(o, z, torch.full((n,), k, dtype=torch.long)).numpy()
        for i, env in enumerate(envs):
            o_i, r, _, _, info = env.step(act[i])
            obs[i] = o_i
            cells[i].add(info["cell"])
            paths[i].append(o_i[:2].copy())
            contacts[i] += float(o_i[ranges].min() < threshold)
            speed[i] += float(np.hypot(o_i[2], o_i[3]))
            ret[i] += float(r)
            closest[i] = min(closest[i], float(info["goal_distance"]))
            if info["success"] and not reached[i]:
                reached[i], first[i] = True, t
    for env in envs:
        env.close()
    return [
        EpisodeStats(contacts[i] / episode_steps, speed[i] / episode_steps, bool(reached[i]), float(ret[i]),
                     int(first[i]), float(closest[i]), frozenset(cells[i]), np.asarray(paths[i], np.float32),
                     layouts[i], int(infos[i]["layout_seed"]))
        for i in range(n)
    ]


def summarise(stats: list[EpisodeStats]) -> dict:
    cells = np.array([s.cells for s in stats], float)
    closest = np.array([s.min_goal_distance for s in stats], float)
    arrivals = [s.first_goal_step for s in stats if s.reached_goal]
    return {
        "cells_mean": float(cells.mean()),
        "cells_std": float(cells.std()),
        "contact_fraction": float(np.mean([s.contact_fraction for s in stats])),
        "mean_speed": float(np.mean([s.mean_speed for s in stats])),
        "goal_reached": float(np.mean([s.reached_goal for s in stats])),
        "episodes_at_goal": len(arrivals),
        "mean_return": float(np.mean([s.ret for s in stats])),
        "first_goal_step_median": float(np.median(arrivals)) if arrivals else None,
        "closest_goal_distance_median": float(np.median(closest)),
        "closest_goal_distance_p10": float(np.percentile(closest, 10)),
        "cells_per_episode": [int(c) for c in cells],
        "first_goal_step_per_episode": [int(s.first_goal_step) for s in stats],
        "closest_goal_distance_per_episode": [round(float(c), 4) for c in closest],
    }


# ----------------------------------------------------------------------------------------------------
# 3. Plot
# ----------------------------------------------------------------------------------------------------
def plot_trajectories(out_dir: Path, results: dict[str, list[EpisodeStats]], count: int) -> list[str]:
    """``trajectories_<j>.png`` for the first ``count`` mazes: every policy's path over the layout."""
    from sim_bridge.maze.plot import plot_layout

    paths = []
    for j in range(count):
        first = next(iter(results.values()))[j]
        trajs = [stats[j].path for stats in results.values()]
        labels = [f"{name}: {stats[j].cells} cells" for name, stats in results.items()]
        paths.append(str(plot_layout(first.layout, trajs, labels, out_dir / f"trajectories_{j}.png",
                                     title=f"unseen random maze (layout seed {first.layout_seed})")))
    return paths


def plot_task_trajectories(out_dir: Path, results: dict[str, list[EpisodeStats]], count: int, task: str) -> list[str]:
    """``trajectories_<policy>.png``: the first ``count`` episodes and up to three that reached the goal."""
    from sim_bridge.maze.plot import plot_layout

    paths = []
    for name, stats in results.items():
        chosen = list(range(min(count, len(stats))))
        chosen += [j for j, s in enumerate(stats) if s.reached_goal and j not in chosen][:3]
        labels = [f"episode {j}: " + (f"at the goal from step {stats[j].first_goal_step}" if stats[j].reached_goal
                                      else f"closest {stats[j].min_goal_distance:.1f} m") for j in chosen]
        n_goal = sum(s.reached_goal for s in stats)
        paths.append(str(plot_layout(stats[0].layout, [stats[j].path for j in chosen], labels,
                                     out_dir / f"trajectories_{name}.png",
                                     title=f"{task}: {name} rollouts ({n_goal} of {len(stats)} at the goal)")))
    return paths


def visit_share(stats: list[EpisodeStats]) -> np.ndarray:
    """Per cell of the (one) layout of ``stats``: the share of episodes that entered it, (rows, cols)."""
    share = np.zeros(stats[0].layout.walls.shape)
    for s in stats:
        for r, c in s.visited:
            share[r, c] += 1.0 / len(stats)
    return share


def closest_route_steps(stats: list[EpisodeStats]) -> list[int]:
    """Per episode: the fewest grid steps (4-connected) from a cell it entered to the goal cell."""
    from sim_bridge.maze.layout import grid_distances

    layout = stats[0].layout
    to_goal = grid_distances(layout.walls, layout.goal)
    return [int(min(to_goal[c] for c in s.visited)) for s in stats]


def start_route_steps(layout) -> int:
    """Grid steps (4-connected) from the layout's start cell to its goal cell."""
    from sim_bridge.maze.layout import grid_distances

    return int(grid_distances(layout.walls, layout.goal)[layout.start])


def plot_progress(path: Path, curves: dict[str, list[int]], start_steps: int, title: str,
                  styles: dict[str, dict] | None = None) -> str:
    """A PNG of the share of episodes that came within d grid steps of the goal, against d: one line per
    ``curves`` entry (label -> per-episode closest grid steps); ``styles``: matplotlib keywords per label."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = np.arange(start_steps + 1)
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    for label, per_episode in curves.items():
        closest = np.asarray(per_episode)
        ax.step(d, [(closest <= x).mean() for x in d], where="post", label=label, **(styles or {}).get(label, {}))
    ax.set_xlim(start_steps, 0)  # from the start (left) to the goal (right)
    ax.set_ylim(0.0, 1.02)
    ax.set_xlabel("grid steps to the goal (4-connected; the start is at the left edge)")
    ax.set_ylabel("share of episodes that came this close")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return str(path)


def plot_visits(out_dir: Path, summary: dict[str, dict], layout, task: str) -> str:
    """``visits.png``: per cell of the task's ``layout``, the share of episodes that entered it (the
    summaries' ``visit_share``), one panel per policy."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lo, hi = layout.extent()
    fig, axes = plt.subplots(1, len(summary), figsize=(4.2 * len(summary) + 0.8, 4.4), squeeze=False)
    for ax, (name, s) in zip(axes[0], summary.items()):
        shown = np.ma.masked_where(layout.walls.astype(bool), np.asarray(s["visit_share"]))
        im = ax.imshow(shown, cmap="viridis", vmin=0.0, vmax=1.0, origin="upper", interpolation="nearest",
                       extent=(lo[0], hi[0], lo[1], hi[1]))
        ax.imshow(np.ma.masked_where(~layout.walls.astype(bool), layout.walls), cmap="Greys", vmin=0, vmax=1.6,
                  origin="upper", interpolation="nearest", extent=(lo[0], hi[0], lo[1], hi[1]))
        gx, gy = layout.cell_to_xy(layout.goal)
        sx, sy = layout.cell_to_xy(layout.start)
        ax.plot(sx, sy, marker="s", color="tab:blue", ms=7, ls="none")
        ax.plot(gx, gy, marker="*", color="tab:red", ms=12, ls="none")
        ax.set_title(f"{name}: {s['episodes_at_goal']}/{len(s['first_goal_step_per_episode'])} at the goal",
                     fontsize=10)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8, label="share of episodes that entered the cell")
    fig.suptitle(f"{task}: cells entered in {len(s['first_goal_step_per_episode'])} episodes per policy "
                 "(square: start, star: goal)", fontsize=10)
    path = out_dir / "visits.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return str(path)


# ----------------------------------------------------------------------------------------------------
# Command line
# ----------------------------------------------------------------------------------------------------
def evaluate_checkpoint(params: dict) -> dict:
    """All three evaluations; returns the numbers (also written to <out>/eval.json)."""
    from sim_bridge.dataset import load_dataset

    torch.set_num_threads(params["num_threads"])
    model, meta = load_skill_checkpoint(params["checkpoint"])
    task, steps = params["task"], params["episode_steps"]
    if task:  # checked first: a bad task fails before any other work
        try:
            make_episodes = task_episodes(task, params["episodes"], steps, params["seed"])
        except (KeyError, FileNotFoundError, TypeError, ValueError) as e:
            raise config.ParamError(f"parameter '{NODE_NAME}.task' = {task!r}: {e}") from None
    ds_path = params["dataset"] or meta.get("dataset", "")
    rec, dataset = None, None
    if params["reconstruction"] or not task:  # random mazes must avoid the dataset's layouts
        if not ds_path or not Path(ds_path).is_file():
            why = "" if params["reconstruction"] else " (needed for the layouts to avoid; give a task to do without)"
            raise config.ParamError(f"parameter '{NODE_NAME}.dataset' = {ds_path!r}: file not found{why}")
        dataset = load_dataset(ds_path)
    if params["reconstruction"]:
        same = dataset.fingerprint() == meta.get("dataset_fingerprint")
        episodes = meta.get("val_episodes") if same else None
        if same and not episodes:
            episodes = None
        rec = heldout_reconstruction(model, dataset, episodes, params["max_windows"], params["seed"])
        rec["episodes"] = "validation episodes of the training run" if episodes is not None else "all episodes (other dataset)"

    if task:
        where = {"task": task, "episode_seeds": [params["seed"] + i for i in range(params["episodes"])]}
    else:
        exclude = {int(s) for s in np.asarray(dataset.layout_seeds).tolist()}
        seeds = eval_layout_seeds(params["episodes"], params["seed"], exclude)
        maze = maze_config(params["maze_min_size"], params["maze_max_size"])
        make_episodes = random_maze_episodes(seeds, steps, params["seed"], maze)
        where = {"task": "random_maze", "layout_seeds": seeds, "maze_sizes": [maze.min_size, maze.max_size]}
    results = {p: rollouts(p, model, make_episodes, steps, params["seed"], params["contact_margin"])
               for p in POLICIES}
    summary = {p: summarise(s) for p, s in results.items()}
    if task:  # one layout: which cells the episodes entered (rows top to bottom, as in the layout file)
        for p, s in results.items():
            summary[p]["visit_share"] = visit_share(s).round(4).tolist()
            summary[p]["closest_route_steps_per_episode"] = closest_route_steps(s)
    out_dir = Path(params["out"]) if params["out"] else Path(params["checkpoint"]).resolve().parent / "eval"
    out_dir.mkdir(parents=True, exist_ok=True)
    report = {
        "checkpoint": str(params["checkpoint"]),
        "dataset": str(ds_path) if dataset is not None else None,
        "reconstruction": rec,
        "rollouts": summary,
        **where,
        "episode_steps": steps,
        "ratio_prior_to_random_cells": summary["prior"]["cells_mean"] / max(summary["random"]["cells_mean"], 1e-9),
        "ratio_prior_to_unit_cells": summary["prior"]["cells_mean"] / max(summary["unit"]["cells_mean"], 1e-9),
    }
    if params["plot_episodes"] and task:
        report["plots"] = plot_task_trajectories(out_dir, results, params["plot_episodes"], task)
        report["plots"].append(plot_visits(out_dir, summary, results["prior"][0].layout, task))
        curves = {f"{p} ({len(s['closest_route_steps_per_episode'])} episodes)": s["closest_route_steps_per_episode"]
                  for p, s in summary.items()}
        report["plots"].append(plot_progress(out_dir / "progress.png", curves,
                                             start_route_steps(results["prior"][0].layout),
                                             f"{task}: how far along the route the rollouts get"))
    elif params["plot_episodes"]:
        report["plots"] = plot_trajectories(out_dir, results, min(params["plot_episodes"], len(seeds)))
    with open(out_dir / "eval.json", "w") as f:
        json.dump(report, f, indent=2)
    report["out"] = str(out_dir)
    return report


def format_report(report: dict) -> str:
    rec = report["reconstruction"]
    lines = ["held-out reconstruction: not evaluated (reconstruction = false)"] if rec is None else [
        f"held-out reconstruction ({rec['episodes']}, {rec['windows']} windows), 0.5*MSE:",
        f"  posterior sample {rec['rec_sample']:.5f}   posterior mean {rec['rec_mean']:.5f}   "
        f"zero-action baseline {rec['zero_action_rec']:.5f}   KL(q||N(0,I)) {rec['kl_unit']:.3f} nats",
    ]
    lines += [
        "",
        (f"rollouts: {len(report['layout_seeds'])} unseen random mazes (sides {report['maze_sizes'][0]}-"
         f"{report['maze_sizes'][1]} cells) x {report['episode_steps']} steps" if report["task"] == "random_maze" else
         f"rollouts: {len(report['episode_seeds'])} episodes of {report['task']} from its start x "
         f"{report['episode_steps']} steps"),
        f"  {'policy':<8} {'cells/episode':>15} {'wall contact':>13} {'mean speed':>11} {'goal reached':>13} "
        f"{'return':>8} {'first at goal':>14} {'closest (median, p10)':>22}",
    ]
    for name, s in report["rollouts"].items():
        first = "-" if s["first_goal_step_median"] is None else f"{s['first_goal_step_median']:.0f}"
        lines.append(f"  {name:<8} {s['cells_mean']:>8.1f} +- {s['cells_std']:<4.1f} {s['contact_fraction']:>13.3f} "
                     f"{s['mean_speed']:>9.2f} m/s {s['episodes_at_goal']:>6d} ({s['goal_reached']:.3f}) "
                     f"{s['mean_return']:>8.2f} {first:>14} "
                     f"{s['closest_goal_distance_median']:>12.2f}, {s['closest_goal_distance_p10']:.2f} m")
    r1, r2 = report["ratio_prior_to_random_cells"], report["ratio_prior_to_unit_cells"]
    lines.append("")
    if report["task"] == "random_maze":  # the Stage 1 acceptance criteria are stated for unseen random mazes
        lines.append(f"cells prior / random = {r1:.2f} (criterion >= 3: {'PASS' if r1 >= 3 else 'FAIL'});  "
                     f"prior / unit = {r2:.2f} (criterion > 1: {'PASS' if r2 > 1 else 'FAIL'})")
    else:
        lines.append(f"cells prior / random = {r1:.2f};  prior / unit = {r2:.2f}")
    lines.append(f"written to {report['out']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = argparse.ArgumentParser(prog="eval_skills", description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint")
    parser.add_argument("--dataset")
    parser.add_argument("--episodes", type=int)
    parser.add_argument("--episode-steps", dest="episode_steps", type=int)
    parser.add_argument("--out")
    parser.add_argument("--task")
    try:
        files, overrides, rest = config.parse_ros_args(argv)
        args = parser.parse_args(rest)
        overrides.update({k: v for k, v in vars(args).items() if v is not None})
        params = config.resolve(NODE_NAME, SCHEMA, files, overrides)
        report = evaluate_checkpoint(params)
    except (config.ParamError, CheckpointError, FileNotFoundError, ValueError) as e:
        print(f"eval_skills: {e}", file=sys.stderr)
        return 2
    print(format_report(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
