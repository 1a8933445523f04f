"""Evaluate a Stage 1 skill checkpoint: held-out reconstruction and prior rollouts in unseen mazes.

    python -m skill_critic_ros.tools.eval_skills --checkpoint C [--dataset D] [--episodes N] [--out DIR]
        [--episode-steps T] [--params-file F] [--set name=value]

1. Reconstruction error on the validation EPISODES of the checkpoint's training run (all windows of the
   dataset if the dataset is not the one it was trained on): 0.5 * MSE between tanh(g(s, z, k)) and the
   demo actions, with z from a posterior sample (the training loss term) and from the posterior mean.
2. Rollouts in fresh random mazes whose layout seeds are disjoint from the dataset's, one maze per
   episode, the same mazes and starts for every policy:
     prior   -- every H steps z = squash_z(u), u ~ p(u | s) (learned skill prior); each step a = tanh(m)
     unit    -- the same, u ~ N(0, I) (skills without the prior)
     random  -- a ~ U[-1, 1]^2 every step
   Metrics per episode: distinct grid cells visited; wall-contact fraction (steps whose smallest
   rangefinder reading is below the particle radius + ``contact_margin``: the rays start at the particle
   centre, so a reading of one radius means touching; with 16 rays the smallest reading overestimates
   the wall distance by at most 1/cos(11.25 deg) = 2 %); mean speed; goal reached.
   Default horizon and maze size are those of the Stage 2 tasks (2000-step episodes, sides 15-21
   cells). Short episodes in small mazes cap the coverage of any policy: the cells it can enter are
   bounded by its travel distance (about 1 cell per metre at the demonstrations' ~2.8 m/s), while
   random forces on this lightly damped point mass already drift at ~1.3 m/s.
3. ``trajectories_<j>.png``: the prior, unit and random trajectories drawn over a few of the mazes.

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
    cells: int
    contact_fraction: float
    mean_speed: float
    reached_goal: bool
    path: np.ndarray = field(repr=False)  # (T+1, 2) positions
    layout: object = field(repr=False, default=None)
    layout_seed: int = -1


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
def rollouts(policy: str, model: SkillModel, layout_seeds: list[int], episode_steps: int, seed: int,
             contact_margin: float, maze=None) -> list[EpisodeStats]:
    """Run one episode per layout seed with ``policy`` (see module docstring), all envs in lockstep."""
    from sim_bridge.maze.mjcf import PARTICLE_RADIUS
    from sim_bridge.registry import make_env

    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r}; allowed: {POLICIES}")
    n = len(layout_seeds)
    kw = {} if maze is None else {"maze": maze}
    envs = [make_env("random_maze", max_episode_steps=episode_steps, seed=seed + i, **kw) for i in range(n)]
    obs = np.stack([env.reset_to_layout(s)[0] for env, s in zip(envs, layout_seeds)])
    layouts = [env.layout for env in envs]
    ranges = np.array([i for i, lab in enumerate(envs[0].spec.obs_labels) if lab.startswith("range_")])
    cells = [{layouts[i].xy_to_cell(obs[i, :2])} for i in range(n)]
    paths = [[obs[i, :2].copy()] for i in range(n)]
    contacts = np.zeros(n)
    speed = np.zeros(n)
    reached = np.zeros(n, bool)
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
            o_i, _, _, _, info = env.step(act[i])
            obs[i] = o_i
            cells[i].add(info["cell"])
            paths[i].append(o_i[:2].copy())
            contacts[i] += float(o_i[ranges].min() < threshold)
            speed[i] += float(np.hypot(o_i[2], o_i[3]))
            reached[i] |= bool(info["success"])
    for env in envs:
        env.close()
    return [
        EpisodeStats(len(cells[i]), contacts[i] / episode_steps, speed[i] / episode_steps, bool(reached[i]),
                     np.asarray(paths[i], np.float32), layouts[i], int(layout_seeds[i]))
        for i in range(n)
    ]


def summarise(stats: list[EpisodeStats]) -> dict:
    cells = np.array([s.cells for s in stats], float)
    return {
        "cells_mean": float(cells.mean()),
        "cells_std": float(cells.std()),
        "contact_fraction": float(np.mean([s.contact_fraction for s in stats])),
        "mean_speed": float(np.mean([s.mean_speed for s in stats])),
        "goal_reached": float(np.mean([s.reached_goal for s in stats])),
        "cells_per_episode": [int(c) for c in cells],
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


# ----------------------------------------------------------------------------------------------------
# Command line
# ----------------------------------------------------------------------------------------------------
def evaluate_checkpoint(params: dict) -> dict:
    """All three evaluations; returns the numbers (also written to <out>/eval.json)."""
    from sim_bridge.dataset import load_dataset

    torch.set_num_threads(params["num_threads"])
    model, meta = load_skill_checkpoint(params["checkpoint"])
    ds_path = params["dataset"] or meta.get("dataset", "")
    if not ds_path or not Path(ds_path).is_file():
        raise config.ParamError(f"parameter '{NODE_NAME}.dataset' = {ds_path!r}: file not found")
    dataset = load_dataset(ds_path)
    same = dataset.fingerprint() == meta.get("dataset_fingerprint")
    episodes = meta.get("val_episodes") if same else None
    if same and not episodes:
        episodes = None
    rec = heldout_reconstruction(model, dataset, episodes, params["max_windows"], params["seed"])
    rec["episodes"] = "validation episodes of the training run" if episodes is not None else "all episodes (other dataset)"

    exclude = {int(s) for s in np.asarray(dataset.layout_seeds).tolist()}
    seeds = eval_layout_seeds(params["episodes"], params["seed"], exclude)
    maze = maze_config(params["maze_min_size"], params["maze_max_size"])
    results = {p: rollouts(p, model, seeds, params["episode_steps"], params["seed"], params["contact_margin"], maze)
               for p in POLICIES}
    summary = {p: summarise(s) for p, s in results.items()}
    out_dir = Path(params["out"]) if params["out"] else Path(params["checkpoint"]).resolve().parent / "eval"
    out_dir.mkdir(parents=True, exist_ok=True)
    report = {
        "checkpoint": str(params["checkpoint"]),
        "dataset": str(ds_path),
        "reconstruction": rec,
        "rollouts": summary,
        "layout_seeds": seeds,
        "episode_steps": params["episode_steps"],
        "maze_sizes": [maze.min_size, maze.max_size],
        "ratio_prior_to_random_cells": summary["prior"]["cells_mean"] / max(summary["random"]["cells_mean"], 1e-9),
        "ratio_prior_to_unit_cells": summary["prior"]["cells_mean"] / max(summary["unit"]["cells_mean"], 1e-9),
    }
    if params["plot_episodes"]:
        report["plots"] = plot_trajectories(out_dir, results, min(params["plot_episodes"], len(seeds)))
    with open(out_dir / "eval.json", "w") as f:
        json.dump(report, f, indent=2)
    report["out"] = str(out_dir)
    return report


def format_report(report: dict) -> str:
    rec = report["reconstruction"]
    lines = [
        f"held-out reconstruction ({rec['episodes']}, {rec['windows']} windows), 0.5*MSE:",
        f"  posterior sample {rec['rec_sample']:.5f}   posterior mean {rec['rec_mean']:.5f}   "
        f"zero-action baseline {rec['zero_action_rec']:.5f}   KL(q||N(0,I)) {rec['kl_unit']:.3f} nats",
        "",
        f"rollouts: {len(report['layout_seeds'])} unseen random mazes (sides {report['maze_sizes'][0]}-"
        f"{report['maze_sizes'][1]} cells) x {report['episode_steps']} steps",
        f"  {'policy':<8} {'cells/episode':>15} {'wall contact':>13} {'mean speed':>11} {'goal reached':>13}",
    ]
    for name, s in report["rollouts"].items():
        lines.append(f"  {name:<8} {s['cells_mean']:>8.1f} +- {s['cells_std']:<4.1f} {s['contact_fraction']:>13.3f} "
                     f"{s['mean_speed']:>9.2f} m/s {s['goal_reached']:>12.2f}")
    r1, r2 = report["ratio_prior_to_random_cells"], report["ratio_prior_to_unit_cells"]
    lines += [
        "",
        f"cells prior / random = {r1:.2f} (criterion >= 3: {'PASS' if r1 >= 3 else 'FAIL'});  "
        f"prior / unit = {r2:.2f} (criterion > 1: {'PASS' if r2 > 1 else 'FAIL'})",
        f"written to {report['out']}",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = argparse.ArgumentParser(prog="eval_skills", description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint")
    parser.add_argument("--dataset")
    parser.add_argument("--episodes", type=int)
    parser.add_argument("--episode-steps", dest="episode_steps", type=int)
    parser.add_argument("--out")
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
