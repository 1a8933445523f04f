"""A finished Stage 2 run's final policies on more evaluation episodes than its periodic evaluations (issue 6).

    .venv/bin/python benchmarks/eval_run.py runs/experiments/paired/xlong/diagonal_maze/skill_critic_dz10_clip_s4 --episodes 20

A run's final evaluation (``eval_episodes``, 4 at the xlong budget) decides the replication's criterion.
This tool asks how much of it is the few episodes: it loads the run's ``checkpoint.pt`` (its saved config
and final weights), and runs the same deterministic policies (``core.runner.evaluation_rollouts``) on ``--episodes``
episodes with the same fixed reset seeds as the run's evaluations (``eval_episode_seed``), so the first
``eval_episodes`` of them are the run's final evaluation again. One table row per run: mean return,
episodes that reached the goal, time to goal over those, and the returns of the first ``eval_episodes``.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def eval_run(path: Path, episodes: int) -> dict:
    """Roll out the final deterministic policies of the run at ``path`` (a run directory or checkpoint.pt)."""
    from benchmarks.report import final_agent
    from skill_critic_ros.core.runner import CHECKPOINT_NAME, evaluation_rollouts

    ckpt = path / CHECKPOINT_NAME if path.is_dir() else path
    state, cfg, env, agent = final_agent(ckpt)
    runs = evaluation_rollouts(agent, env, episodes, cfg.seed)
    env.close()
    reached = [r.time_to_goal for r in runs if r.success]
    return {"run": ckpt.parent.name if ckpt.name == CHECKPOINT_NAME else str(ckpt),
            "algo": cfg.algo, "seed": cfg.seed, "env_steps": int(state["env_steps"]),
            "returns": [float(r.ret) for r in runs], "successes": [bool(r.success) for r in runs],
            "time_to_goal": float(np.mean(reached)) if reached else math.nan, "eval_episodes": cfg.eval_episodes}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="run directories or checkpoint.pt files")
    ap.add_argument("--episodes", type=int, default=20, help="evaluation episodes per run (default 20)")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error("--episodes must be >= 1")
    print(f"| run | algo | seed | env steps | mean return ({args.episodes} episodes) | at the goal | "
          "time to goal (those at the goal) | returns of the run's own evaluation episodes |")
    print("|---|---|---|---|---|---|---|---|")
    for path in args.runs:
        r = eval_run(path, args.episodes)
        first = ", ".join(f"{x:.0f}" for x in r["returns"][: r["eval_episodes"]])
        ttg = "-" if math.isnan(r["time_to_goal"]) else f"{r['time_to_goal']:.0f}"
        print(f"| {r['run']} | {r['algo']} | {r['seed']} | {r['env_steps']} | {np.mean(r['returns']):.0f} | "
              f"{sum(r['successes'])}/{len(r['successes'])} | {ttg} | {first} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
