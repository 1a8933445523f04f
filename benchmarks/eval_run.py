"""A finished Stage 2 run's final policies on more evaluation episodes than its periodic evaluations (issue 6).

    .venv/bin/python benchmarks/eval_run.py runs/experiments/paired/xlong/diagonal_maze/skill_critic_dz10_clip_s4 --episodes 20

A run's final evaluation (``eval_episodes``, 4 at the xlong budget) decides the replication's criterion.
This tool asks how much of it is the few episodes: it loads the run's ``checkpoint.pt`` (its saved config
and final weights), and runs the same deterministic policies (``core.runner.evaluation_rollouts``) on ``--episodes``
episodes with the same fixed reset seeds as the run's evaluations (``eval_episode_seed``), so the first
``eval_episodes`` of them are the run's final evaluation again. One table row per run: mean return,
episodes that reached the goal, time to goal over those, and the returns of the first ``eval_episodes``.

``--modes`` asks which level's determinism decides the result: ``mean`` is the evaluation (both levels
act with their means), ``hl-sample`` samples the skills from pi_z as in training (the LL at its mean),
``ll-sample`` the actions from pi_a (the HL at its mean), ``sample`` both, as the training episodes do.
A sampled episode is seeded by its reset seed (``core.runner.evaluation_rollouts``), so it repeats.

``--hl-from`` / ``--ll-from`` take that level's policy from another checkpoint of the same algorithm and
Stage 1 (an earlier checkpoint of the run, say): which level's change between two checkpoints loses a
route. ``--plot PNG`` draws the first episode of every row over the task's layout (maze tasks).

    .venv/bin/python benchmarks/eval_run.py RUN_DIR --episodes 20 --modes mean hl-sample ll-sample sample
    .venv/bin/python benchmarks/eval_run.py CKPT_A CKPT_B --hl-from CKPT_C --plot routes.png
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


MODES = {"mean": (False, False), "hl-sample": (True, False), "ll-sample": (False, True), "sample": (True, True)}


def _checkpoint(path: Path) -> Path:
    from skill_critic_ros.core.runner import CHECKPOINT_NAME

    return path / CHECKPOINT_NAME if path.is_dir() else path


def short_name(ckpt: Path) -> str:
    """A checkpoint's label: its run directory's name, with the file's name unless it is checkpoint.pt."""
    from skill_critic_ros.core.runner import CHECKPOINT_NAME

    return ckpt.parent.name if ckpt.name == CHECKPOINT_NAME else f"{ckpt.parent.name}/{ckpt.name}"


def load_level(agent, cfg, level: str, path: Path) -> None:
    """Put the ``level`` ("hl" or "ll") policy of the checkpoint at ``path`` into ``agent`` (built from
    ``cfg``); ValueError unless that checkpoint is of the same algorithm on the same Stage 1 and task."""
    from skill_critic_ros.core.algo import AlgoConfig
    from skill_critic_ros.core.io import safe_torch_load
    from skill_critic_ros.core.runner import same_input_content

    other = safe_torch_load(_checkpoint(path))
    ocfg = AlgoConfig.from_saved(other["config"])
    for name in ("algo", "task"):
        if getattr(ocfg, name) != getattr(cfg, name):
            raise ValueError(f"{path}: {name} {getattr(ocfg, name)!r} is not the run's {getattr(cfg, name)!r}")
    mine, theirs = cfg.path("skill_checkpoint"), ocfg.path("skill_checkpoint")
    if theirs != mine and not same_input_content("skill_checkpoint", theirs, mine):
        raise ValueError(f"{path}: its Stage 1 ({theirs}) is not the run's ({mine}), or cannot be read")
    weights = other["learner"]["agent"][level]
    (agent.load_hl_state_dict if level == "hl" else agent.load_ll_state_dict)(weights)


def load_run(path: Path, hl_from: Path | None = None, ll_from: Path | None = None) -> dict:
    """The final policies of the run at ``path`` (a run directory or checkpoint.pt), with ``hl_from`` /
    ``ll_from`` that level's policy from another checkpoint (``load_level``): its label, state, config,
    environment and agent, for ``rollouts``."""
    from benchmarks.report import final_agent

    ckpt = _checkpoint(path)
    state, cfg, env, agent = final_agent(ckpt)
    for level, other in (("hl", hl_from), ("ll", ll_from)):
        if other is not None:
            load_level(agent, cfg, level, other)
    name = short_name(ckpt)
    name += "".join(f" ({lv} from {short_name(_checkpoint(o))})" for lv, o in (("HL", hl_from), ("LL", ll_from))
                    if o is not None)
    return {"run": name, "state": state, "cfg": cfg, "env": env, "agent": agent}


def rollouts(loaded: dict, episodes: int, mode: str = "mean") -> dict:
    """``episodes`` evaluation episodes of a ``load_run`` result: deterministic (``mode`` "mean"), or with
    the HL's and/or LL's samples (``MODES``). One table row (returns, successes, time to goal, episode 0's
    positions)."""
    from benchmarks.report import PositionTrace
    from skill_critic_ros.core.runner import evaluation_rollouts

    cfg = loaded["cfg"]
    hl_sample, ll_sample = MODES[mode]
    traced = PositionTrace(loaded["env"])
    runs = evaluation_rollouts(loaded["agent"], traced, episodes, cfg.seed, hl_sample=hl_sample, ll_sample=ll_sample)
    reached = [r.time_to_goal for r in runs if r.success]
    return {"run": loaded["run"],
            "algo": cfg.algo, "mode": mode, "seed": cfg.seed, "env_steps": int(loaded["state"]["env_steps"]),
            "returns": [float(r.ret) for r in runs], "successes": [bool(r.success) for r in runs],
            "time_to_goal": float(np.mean(reached)) if reached else math.nan, "eval_episodes": cfg.eval_episodes,
            "task": cfg.task, "xy": np.array(traced.episodes[0])}


def eval_run(path: Path, episodes: int, mode: str = "mean", hl_from: Path | None = None,
             ll_from: Path | None = None) -> dict:
    """``rollouts`` of ``load_run(path, hl_from, ll_from)`` in one ``mode``."""
    loaded = load_run(path, hl_from, ll_from)
    try:
        return rollouts(loaded, episodes, mode)
    finally:
        loaded["env"].close()


def plot_rows(rows: list[dict], path: Path) -> Path | None:
    """The first episode of each row over the task's layout (None if the task has no built-in layout)."""
    from benchmarks.report import goal_radius
    from sim_bridge.maze.layout import builtin_layout, builtin_layout_names
    from sim_bridge.maze.plot import plot_layout

    task = rows[0]["task"]
    if task not in builtin_layout_names():
        return None
    labels = [f"{r['run']}, {r['mode']}: return {r['returns'][0]:.0f}" for r in rows]
    return plot_layout(builtin_layout(task), [r["xy"] for r in rows], labels, path, goal_radius=goal_radius(task),
                       title=f"{task}: evaluation episode 0 of each run")


def main(argv: list[str] | None = None) -> int:
    from skill_critic_ros.core.io import CheckpointError

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="run directories or checkpoint.pt files")
    ap.add_argument("--episodes", type=int, default=20, help="evaluation episodes per run (default 20)")
    ap.add_argument("--modes", nargs="+", choices=list(MODES), default=["mean"],
                    help="which levels act with their means: mean (the evaluation, default), hl-sample, "
                         "ll-sample, sample (both sampled, as in training)")
    ap.add_argument("--hl-from", type=Path, help="act with the HL policy of this checkpoint (same algo and Stage 1)")
    ap.add_argument("--ll-from", type=Path, help="act with the LL policy of this checkpoint (same algo and Stage 1)")
    ap.add_argument("--plot", type=Path, metavar="PNG", help="draw the first episode of every row (maze tasks)")
    args = ap.parse_args(argv)
    if args.episodes < 1:
        ap.error("--episodes must be >= 1")
    print(f"| run | algo | policies | seed | env steps | mean return ({args.episodes} episodes) | at the goal | "
          "time to goal (those at the goal) | returns of the first eval_episodes (with mean: the run's own evaluation) |")
    print("|---|---|---|---|---|---|---|---|---|")
    rows = []
    for path in args.runs:
        try:
            loaded = load_run(path, args.hl_from, args.ll_from)  # once per run, for all its modes
        except (ValueError, CheckpointError, OSError) as e:
            print(f"eval_run: {path}: {e}", file=sys.stderr)
            return 2
        try:
            for mode in args.modes:
                r = rollouts(loaded, args.episodes, mode)
                rows.append(r)
                first = ", ".join(f"{x:.0f}" for x in r["returns"][: r["eval_episodes"]])
                ttg = "-" if math.isnan(r["time_to_goal"]) else f"{r['time_to_goal']:.0f}"
                print(f"| {r['run']} | {r['algo']} | {mode} | {r['seed']} | {r['env_steps']} | "
                      f"{np.mean(r['returns']):.0f} | {sum(r['successes'])}/{len(r['successes'])} | {ttg} | {first} |",
                      flush=True)
        finally:
            loaded["env"].close()  # as eval_run() does, also when a rollout raises
    if args.plot is not None:
        tasks = {r["task"] for r in rows}
        if len(tasks) > 1:
            print(f"eval_run: no plot, the runs are of several tasks ({sorted(tasks)})", file=sys.stderr)
            return 2
        out = plot_rows(rows, args.plot)
        print(f"plot: {out}" if out is not None else f"eval_run: no plot, {rows[0]['task']} has no built-in layout",
              file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
