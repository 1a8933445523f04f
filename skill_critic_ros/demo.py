"""``skill_critic_demo``: the whole pipeline on the embedded default, in about ten minutes on 2 cores.

    skill_critic_demo                    # or: make demo
    skill_critic_demo --fresh            # redo every step
    skill_critic_demo --out runs/demo2 --set total_steps=20000

Steps (each one is reused when its output is already complete; ``--fresh`` redoes them all):

1. demonstrations: ``collect_demos`` with its defaults (params/collect_demos.yaml) -> ``<out>/data/demos.h5``;
2. Stage 1: ``pretrain`` with its defaults (params/pretrain.yaml) -> ``<out>/pretrain/skills.pt``;
3. Stage 2 through the node graph: ``skill_critic_bringup train`` on the task (sim_bridge with the step
   gate, skill_selector, ll_policy, trainer as separate processes) with the demo's budget (the
   ``trainer`` section of params/demo.yaml, after the task overlay) -> ``<out>/stage2/``
   (checkpoint.pt, metrics.csv, TensorBoard events, logs/). An interrupted run is resumed;
4. deployment: ``skill_critic_bringup infer`` -- sim_bridge, skill_selector and ll_policy acting from the
   final checkpoint, no trainer -- for ``infer_episodes`` episodes, recording the trajectory;
5. plots: ``<out>/plots/learning_curve.png`` (episode and evaluation return, success) from the trainer's
   CSV and ``<out>/plots/trajectory.png`` (the deployed policy over the maze, with the right-angle
   planner that made the demonstrations for comparison).

Parameters: params/demo.yaml (section ``demo``); ``--set name=value`` for the demo's own ones,
``--set total_steps=N`` (any trainer parameter) for Stage 2. The demo's scale is far below the
paper's (see params/trainer.yaml on scale): it shows the system working end to end, not the paper's
final success rates.
"""
from __future__ import annotations

import argparse
import csv
import math
import shutil
import sys
import time
from pathlib import Path
from typing import Sequence

from skill_critic_ros import config
from skill_critic_ros.config import Param, ParamError

NODE = "demo"
PROG = "skill_critic_demo"
SCHEMA: tuple[Param, ...] = (
    Param("out", str, "output directory of every step"),
    Param("task", str, "maze task of Stage 2 and the plots (a built-in layout name)"),
    Param("algo", str, "Stage 2 algorithm", choices=("skill_critic", "spirl", "reskill", "sac", "bc_sac")),
    Param("infer_episodes", int, "episodes of the deployed policy (step 4)", 1, 100),
)


def _log(text: str) -> None:
    print(f"\n[{PROG}] {text}", flush=True)


# ------------------------------------------------------------------------------------- the steps ---
def demonstrations(out: Path) -> Path:
    """Step 1: the default demonstration set (reused if it loads)."""
    from sim_bridge import demos
    from sim_bridge.dataset import load_dataset

    path = out / "data" / "demos.h5"
    if path.is_file():
        try:
            ds = load_dataset(path)
            _log(f"1/5 demonstrations: reusing {path} ({ds.num_episodes} trajectories)")
            return path
        except Exception as e:  # unreadable: collect again
            _log(f"1/5 demonstrations: {path} is unusable ({e}); collecting again")
    _log(f"1/5 demonstrations: collect_demos (defaults of params/collect_demos.yaml) -> {path}")
    rc = demos.main(["--out", str(path)])
    if rc != 0:
        raise StepFailed("collect_demos", rc)
    return path


def skills(out: Path, dataset: Path) -> Path:
    """Step 2: Stage 1 with the pretrain defaults (reused if complete and made from this dataset)."""
    from skill_critic_ros import pretrain_main

    path = out / "pretrain" / "skills.pt"
    if _skills_complete(path, dataset):
        _log(f"2/5 Stage 1: reusing {path}")
        return path
    _log(f"2/5 Stage 1: pretrain (defaults of params/pretrain.yaml) on {dataset} -> {path}")
    rc = pretrain_main.main(["--set", f"dataset={dataset}", "--set", f"output_dir={path.parent}"])
    if rc != 0:
        raise StepFailed("pretrain", rc)
    return path


def _skills_complete(path: Path, dataset: Path) -> bool:
    if not path.is_file():
        return False
    from sim_bridge.dataset import load_dataset
    from skill_critic_ros.core.io import safe_torch_load

    try:
        meta = safe_torch_load(path)["meta"]
        return (meta.get("epoch") == meta["params"]["epochs"]
                and meta.get("dataset_fingerprint") == load_dataset(dataset).fingerprint())
    except Exception:  # unreadable or of another format: train again
        return False


def stage2(out: Path, p: dict, skills_path: Path, overrides: dict) -> Path:
    """Step 3: Stage 2 through the node graph (reused if it reached total_steps, resumed if it did not)."""
    from skill_critic_ros import bringup

    run_dir = out / "stage2"
    total = _trainer_value("total_steps", p, overrides)
    done_steps = _last_step(run_dir / "metrics.csv")
    ckpt = run_dir / "checkpoint.pt"
    if ckpt.is_file() and done_steps >= total:
        _log(f"3/5 Stage 2: reusing {run_dir} ({done_steps} env steps)")
        return ckpt
    argv = ["train", "--task", p["task"], "--algo", p["algo"], "--params-file", str(demo_params_file()),
            "--log-dir", str(run_dir / "logs"), "-p", f"skill_checkpoint:={skills_path}",
            "-p", f"run_dir:={run_dir}", "-p", f"dataset:={out / 'data' / 'demos.h5'}"]
    if ckpt.is_file():
        argv += ["-p", "resume:=true"]
    elif run_dir.exists():  # a run that never reached its first checkpoint: start it again from scratch
        shutil.rmtree(run_dir)
    for k, v in overrides.items():
        argv += ["-p", f"trainer.{k}:={bringup.format_value(v)}"]
    _log(f"3/5 Stage 2: {'resuming' if ckpt.is_file() else 'training'} {p['algo']} on {p['task']} through "
         f"the node graph for {total} env steps -> {run_dir}\n    {bringup.PROG} {' '.join(argv)}")
    rc = bringup.main(argv)
    if rc != 0 or not ckpt.is_file():
        raise StepFailed("Stage 2 (skill_critic_bringup train)", rc)
    return ckpt


def deploy(out: Path, p: dict, ckpt: Path, skills_path: Path) -> Path:
    """Step 4: the trained policies without a trainer, recording the episodes' observations."""
    from skill_critic_ros import bringup

    record = out / "infer" / "episodes.npz"
    argv = ["infer", "--task", p["task"], "--algo", p["algo"], "--checkpoint", str(ckpt),
            "--episodes", str(p["infer_episodes"]), "--record", str(record), "--log-dir", str(out / "infer" / "logs"),
            "-p", f"skill_checkpoint:={skills_path}"]
    _log(f"4/5 deployment: {bringup.PROG} {' '.join(argv)}")
    rc = bringup.main(argv)
    if rc != 0:
        raise StepFailed("deployment (skill_critic_bringup infer)", rc)
    return record


def plots(out: Path, p: dict, run_dir: Path, record: Path) -> tuple[Path, Path]:
    """Step 5: learning curve and trajectory PNGs."""
    _log("5/5 plots")
    curve = plot_learning_curve(run_dir / "metrics.csv", out / "plots" / "learning_curve.png",
                                f"{p['algo']} on {p['task']} (Stage 2 through the node graph)")
    traj = plot_trajectories(p["task"], record, out / "plots" / "trajectory.png", p["algo"])
    return curve, traj


# ------------------------------------------------------------------------------------------ plots ---
def read_metrics(path: Path) -> dict[str, tuple[list[float], list[float]]]:
    """column -> (steps, values) of the non-empty cells of a MetricLogger CSV."""
    out: dict[str, tuple[list[float], list[float]]] = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            step = float(row["step"])
            for k, v in row.items():
                if k in ("step", "wall_time") or v in ("", None):
                    continue
                xs, ys = out.setdefault(k, ([], []))
                xs.append(step)
                ys.append(float(v))
    return out


def plot_learning_curve(csv_path: Path, png: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = read_metrics(csv_path)
    fig, (ax, ax2, ax3) = plt.subplots(3, 1, figsize=(7.5, 8.5), sharex=True)
    if "episode/return" in m:
        ax.plot(*m["episode/return"], "o-", ms=3, lw=1, label="training episode return")
    if "eval/return" in m:
        ax.plot(*m["eval/return"], "s-", ms=5, lw=1.5, label="evaluation return (deterministic)")
    ax.set_ylabel("return (steps at the goal)")
    ax.legend(fontsize=8)
    ax.set_title(title)
    if "eval/success" in m:
        ax2.plot(*m["eval/success"], "s-", color="tab:green", label="evaluation success rate")
    if "episode/success" in m:
        ax2.plot(*m["episode/success"], ".", color="tab:olive", label="training episode reached the goal")
    # how far the fine-tuned policies moved from the Stage 1 priors (the divergences the duals target)
    for key, label in (("hl/kl", "HL: KL(pi_z || skill prior)"), ("ll/kl", "LL: KL(pi_a || action prior)")):
        if key in m:
            ax3.plot(*m[key], "-", lw=1.2, label=label)
    if ax3.lines:
        ax3.set_yscale("symlog", linthresh=1e-2)
        ax3.legend(fontsize=8)
    ax3.set_ylabel("KL to the prior")
    ax3.set_xlabel("env steps")
    if "schedule/warmup" in m:
        steps, warm = m["schedule/warmup"]
        ends = [s for s, w in zip(steps, warm) if w == 0.0]
        if ends:
            for a in (ax, ax2, ax3):
                a.axvline(ends[0], color="grey", ls="--", lw=1)
            ax2.text(ends[0], 1.02, " end of HL warm-up", fontsize=7, color="grey")
    ax2.set_ylim(-0.05, 1.1)
    ax2.set_ylabel("success")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def plot_trajectories(task: str, record: Path, png: Path, algo: str) -> Path:
    import numpy as np

    from sim_bridge.maze.layout import builtin_layout
    from sim_bridge.maze.plot import planner_trajectory, plot_layout

    layout = builtin_layout(task)
    trajs, labels = [], []
    with np.load(record) as z:
        eps = sorted((k for k in z.files if k.startswith("episode_")), key=lambda k: int(k.split("_")[1]))
        for i, k in enumerate(eps):
            trajs.append(z[k][:, :2])  # pos_x, pos_y: the first two maze observations
            labels.append(f"{algo}, deployed (return {float(z['returns'][i]):.0f})")
    trajs.append(planner_trajectory(layout))
    labels.append("right-angle planner (demonstrator)")
    return plot_layout(layout, trajs, labels, png, title=f"{task}: final policy through the node graph")


# ------------------------------------------------------------------------------------------ main ---
class StepFailed(RuntimeError):
    def __init__(self, step: str, rc: int) -> None:
        super().__init__(f"{step} failed (exit status {rc})")
        self.rc = rc


def demo_params_file() -> Path:
    return config.params_dir() / f"{NODE}.yaml"


def _trainer_value(name: str, p: dict, overrides: dict):
    from skill_critic_ros.core.algo import TRAINER_SCHEMA

    files = [f for f in (config.task_params_file(p["task"]), demo_params_file()) if f]
    return config.resolve("trainer", TRAINER_SCHEMA, files, {**overrides, "task": p["task"]})[name]


def _last_step(csv_path: Path) -> int:
    if not csv_path.is_file():
        return -1
    with open(csv_path, newline="") as f:
        steps = [int(float(r["step"])) for r in csv.DictReader(f) if r.get("step")]
    return max(steps, default=-1)


def parse_args(argv: Sequence[str] | None) -> tuple[dict, dict, bool]:
    """(demo parameters, trainer overrides, fresh)."""
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", help="sets 'out'")
    ap.add_argument("--fresh", action="store_true", help="delete <out> and redo every step")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="a demo parameter (params/demo.yaml) or any trainer parameter; repeatable")
    args = ap.parse_args(argv)
    names = {q.name for q in SCHEMA}
    own, trainer = {}, {}
    for item in args.set:
        k, sep, v = item.partition("=")
        if not sep:
            raise ParamError(f"--set expects name=value, got {item!r}")
        (own if k in names else trainer)[k] = config.parse_value(v)
    if args.out:
        own["out"] = args.out
    p = config.resolve(NODE, SCHEMA, (), own)
    from sim_bridge.maze.layout import builtin_layout_names

    if p["task"] not in builtin_layout_names():
        raise ParamError(f"parameter '{NODE}.task' = {p['task']!r}: allowed one of {builtin_layout_names()}")
    if trainer:
        _trainer_value("total_steps", p, trainer)  # validates the trainer overrides before anything runs
    return p, trainer, args.fresh


def main(argv: Sequence[str] | None = None) -> int:
    t0 = time.perf_counter()
    try:
        p, trainer_overrides, fresh = parse_args(argv)
    except ParamError as e:
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    out = Path(p["out"])
    if fresh and out.exists():
        _log(f"--fresh: removing {out}")
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    times: dict[str, float] = {}

    def timed(name, fn, *a):
        t = time.perf_counter()
        result = fn(*a)
        times[name] = time.perf_counter() - t
        return result

    try:
        dataset = timed("demonstrations", demonstrations, out)
        skills_path = timed("Stage 1", skills, out, dataset)
        ckpt = timed("Stage 2 (graph)", stage2, out, p, skills_path, trainer_overrides)
        record = timed("deployment", deploy, out, p, ckpt, skills_path)
        curve, traj = timed("plots", plots, out, p, ckpt.parent, record)
    except StepFailed as e:
        print(f"{PROG}: {e}; outputs so far in {out}", file=sys.stderr)
        return 130 if e.rc == 130 else 1
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; run it again to continue (finished steps are reused)", file=sys.stderr)
        return 130
    total = time.perf_counter() - t0
    run_dir = ckpt.parent
    print(f"\n[{PROG}] done in {_fmt(total)} ("
          + ", ".join(f"{k} {_fmt(v)}" for k, v in times.items()) + ")")
    print(f"  demonstrations   {dataset}")
    print(f"  Stage 1 skills   {skills_path}  (metrics: {skills_path.parent / 'metrics.csv'})")
    print(f"  Stage 2 run      {run_dir}")
    print(f"    checkpoint     {ckpt}")
    print(f"    metrics        {run_dir / 'metrics.csv'}  (TensorBoard: tensorboard --logdir {run_dir})")
    print(f"    node logs      {run_dir / 'logs'}/")
    print(f"  deployment       {record}  (logs: {out / 'infer' / 'logs'}/)")
    print(f"  plots            {curve}")
    print(f"                   {traj}")
    return 0


def _fmt(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    m, sec = divmod(int(round(s)), 60)
    return f"{m}m{sec:02d}s" if m else f"{s:.1f}s"


if __name__ == "__main__":
    sys.exit(main())
