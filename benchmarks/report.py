"""Report of an experiment (benchmarks/experiments.py): learning curves, trajectory plots, results table.

    .venv/bin/python benchmarks/report.py --experiment main --budget pilot
    .venv/bin/python benchmarks/report.py --experiment main --budget full \
        --extra-run runs/graph/diagonal_maze/skill_critic_s0     # a run of the ROS node graph (trainer node)

Reads every run directory of ``<root>/<experiment>/<budget>/`` (``metrics.csv``, ``run_info.json``,
``done.json``, ``checkpoint.pt``) plus any ``--extra-run`` directory -- the trainer node writes the same
``metrics.csv`` and a checkpoint with its ``config``, so its runs enter the same table with
``pipeline = ros-graph`` -- and writes into ``--out`` (default ``benchmarks/results/<experiment>-<budget>/``):

- ``curves_<task>.png``: evaluation return, evaluation time to goal and training-episode return vs env
  steps; one line per variant (mean over seeds), shaded min-max over seeds;
- ``hl_<task>_s<seed>.png`` and ``ll_<task>_s<seed>.png``: per seed, the HL's and the LL's training
  metrics of the hierarchical runs (goal share of the training episodes, temperature, divergence from the
  prior, with each run's delta_a on the LL's; the critic's batch mean), the LL's from its warm-up end on;
- ``trajectories_<task>_s<seed>.png``: a deterministic rollout of each plotted variant's final policy
  (its checkpoint) from the evaluation start, over the maze layout (sim_bridge.maze.plot.plot_layout);
- ``results.md``: the table (final eval return and the mean eval return over the last 10 % of the steps,
  success, time to goal, env steps to the first success, wall-clock, pipeline), with the budget, seeds,
  commands and the machine each run recorded, and a per-run table of goal-reaching per quarter; also
  written into BENCHMARKS.md between the markers of this experiment and budget (``--benchmarks-md``;
  ``--no-md`` to skip). A run stopped before its total_steps (no ``done.json``) is listed apart, with how
  far it got, and kept out of the table and the figures: its last evaluation is not a final policy's
  (``--include-unfinished`` reports it anyway);
- ``runs/<task>/<variant>[_<pipeline>]_s<seed>/``: the archive of every run in the report, small enough for
  git (``metrics.csv``, ``run_info.json``, ``done.json``, ``final_rollout.npz``: the final policy's
  trajectory and return). ``runs/`` (checkpoints, replay buffers) is not in git and is lost with the
  machine; the next report reads the archive for every run it no longer finds there, so the table and the
  figures of runs made on other machines or in other sessions can be regenerated (``--no-archive`` to skip).
"""
from __future__ import annotations

import argparse
import csv
import functools
import json
import math
import os
import sys
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks.experiments import (  # noqa: E402
    ARCHIVE_DIR, DEFAULT_RUNS_ROOT, DONE_NAME, STAGE1_NAME, archive_run_dir, atomic_write_bytes, atomic_write_json,
    fmt_time, machine, read_json, skill_weights_sha256)

PIPELINE_GRAPH = "ros-graph"
LABELS = {"skill_critic": "Skill-Critic", "spirl": "SPiRL", "reskill": "ReSkill", "sac": "SAC", "bc_sac": "BC+SAC"}
# one colour per variant in every figure (variant_colours): SPiRL orange, Skill-Critic green
COLOURS = {"spirl": "tab:orange", "skill_critic": "tab:green", "reskill": "tab:blue", "sac": "tab:red",
           "bc_sac": "tab:purple"}
SPARE_COLOURS = ("tab:brown", "tab:pink", "tab:gray", "tab:olive", "tab:cyan", "black", "navy", "gold", "teal",
                 "magenta", "lime", "maroon")
WARMUP_ALGOS = ("skill_critic", "reskill")  # LL frozen at the decoder mean for hl_warmup_steps (= SPiRL)
TRAJECTORY_VARIANTS = ("spirl", "skill_critic")  # paper Fig. 4: SPiRL (right angles) vs Skill-Critic (diagonal)


# ----------------------------------------------------------------------------------------------------
# Loading runs
# ----------------------------------------------------------------------------------------------------
PAUSE_FACTOR = 20.0  # a gap between metrics rows this many times their median gap is a pause, not training


@dataclass
class RunData:
    dir: Path
    task: str
    variant: str
    algo: str
    seed: int
    pipeline: str
    columns: dict = field(default_factory=dict)  # metric -> (steps, values) float arrays, NaN rows dropped
    done: dict | None = None
    command: list | None = None
    warmup_steps: int | None = None  # end of the HL warm-up (skill_critic, reskill), None for the others
    machine: str = ""  # run_info.json's machine ("" where not recorded)
    planned_steps: int | None = None  # the run's total_steps (run_info.json, or the trainer node's config)

    def series(self, key: str) -> tuple[np.ndarray, np.ndarray]:
        return self.columns.get(key, (np.zeros(0), np.zeros(0)))

    def last(self, key: str) -> float:
        s, v = self.series(key)
        return float(v[-1]) if len(v) else math.nan

    def last_step(self) -> int:
        return max((int(s[-1]) for s, _ in self.columns.values() if len(s)), default=0)

    def is_unfinished(self) -> bool:
        """Stopped before its total_steps: no done marker and fewer logged steps than planned. Its last
        evaluation is not a final policy's, so the report keeps it out of the table and figures."""
        return self.done is None and self.planned_steps is not None and self.last_step() < self.planned_steps

    def wall_seconds(self) -> float:
        """The run's wall-clock: the harness's sum over its attempts (done.json), else the metrics rows'
        ``wall_time`` span less the pauses in it -- gaps over PAUSE_FACTOR x the median gap between rows:
        a run stopped and resumed in a later session, a fork started by hand after its source (whose rows
        it begins with, so their time counts)."""
        if self.done and "wall_seconds" in self.done:
            return float(self.done["wall_seconds"])
        _, t = self.series("wall_time")
        if len(t) < 2:
            return math.nan
        gaps = np.diff(t)
        median = float(np.median(gaps))
        return float(gaps[gaps <= PAUSE_FACTOR * median].sum()) if median > 0 else float(t[-1] - t[0])

    def first_success_step(self) -> float:
        """Env steps until the goal was first reached (a training episode or an evaluation)."""
        hits = []
        for key in ("episode/success", "eval/success"):
            s, v = self.series(key)
            idx = np.nonzero(v > 0)[0]
            if len(idx):
                if key == "episode/success":  # logged at the episode's end: subtract its remaining steps
                    ls, lv = self.series("episode/length")
                    _, ttg = self.series("episode/time_to_goal")
                    i = idx[0]
                    if len(lv) > i and len(ttg) > i and math.isfinite(ttg[i]):
                        hits.append(float(s[i] - lv[i] + ttg[i]))
                        continue
                hits.append(float(s[idx[0]]))
        return min(hits) if hits else math.nan


def read_metrics(path: Path) -> dict:
    """metrics.csv -> {column: (steps, values)} keeping only the rows where the column is finite."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    cols: dict[str, tuple[list, list]] = defaultdict(lambda: ([], []))
    for r in rows:
        step = float(r["step"])
        for k, v in r.items():
            if k == "step" or v in ("", None):
                continue
            try:
                x = float(v)
            except ValueError:
                continue
            if k.endswith("time_to_goal") or math.isfinite(x):  # keep NaN time-to-goal rows (not reached)
                cols[k][0].append(step)
                cols[k][1].append(x)
    return {k: (np.asarray(s), np.asarray(v)) for k, (s, v) in cols.items()}


def load_run(run_dir: Path, pipeline: str | None = None) -> RunData | None:
    """A run directory of the harness (run_info.json) or of the trainer node (checkpoint config)."""
    run_dir = Path(run_dir)
    if not (run_dir / "metrics.csv").is_file():
        return None
    info_path = run_dir / "run_info.json"
    if info_path.is_file():
        info = read_json(info_path)
        task, variant, algo, seed = info["task"], info["variant"], info["algo"], int(info["seed"])
        pipe, command = info.get("pipeline", "in-process"), info.get("command")
        warmup = info.get("overrides", {}).get("hl_warmup_steps")
        planned = info.get("overrides", {}).get("total_steps")
        host = str(info.get("machine", ""))
    else:  # e.g. the trainer node: its checkpoint holds the resolved config
        cfg = run_config(run_dir)
        if cfg is None:
            return None
        task, algo, seed = cfg["task"], cfg["algo"], int(cfg["seed"])
        variant, pipe, command, warmup = algo, PIPELINE_GRAPH, None, cfg.get("hl_warmup_steps")
        planned, host = cfg.get("total_steps"), ""
    done = read_json(run_dir / DONE_NAME) if (run_dir / DONE_NAME).is_file() else None
    warmup = int(warmup) if warmup is not None and algo in WARMUP_ALGOS else None
    return RunData(run_dir, task, variant, algo, seed, pipeline or pipe, read_metrics(run_dir / "metrics.csv"),
                   done, command, warmup, host, int(planned) if planned is not None else None)


def run_config(run_dir: Path) -> dict | None:
    from skill_critic_ros.core.io import safe_torch_load

    ckpt = Path(run_dir) / "checkpoint.pt"
    return safe_torch_load(ckpt).get("config") if ckpt.is_file() else None


def find_runs(exp_dir: Path) -> list[RunData]:
    runs = []
    for metrics in sorted(exp_dir.glob("*/*/metrics.csv")):
        r = load_run(metrics.parent)
        if r is not None:
            runs.append(r)
    return runs


# ----------------------------------------------------------------------------------------------------
# Archive: what a report needs of a run, kept in git (runs/ is not)
# ----------------------------------------------------------------------------------------------------
ROLLOUT_NAME = "final_rollout.npz"


def run_key(r: RunData) -> tuple[str, str, str, int]:
    return (r.task, r.variant, r.pipeline, r.seed)


def archive_path(archive: Path, r: RunData) -> Path:
    return archive_run_dir(archive, r.task, r.variant, r.seed, r.pipeline)


def merge_runs(live: Sequence[RunData], archived: Sequence[RunData]) -> list[RunData]:
    """One run per (task, variant, pipeline, seed): the one with more env steps, a live one on a tie."""
    best: dict[tuple, RunData] = {}
    for r in [*archived, *live]:  # live last: wins ties
        k = run_key(r)
        if k not in best or r.last_step() >= best[k].last_step():
            best[k] = r
    return list(best.values())


def write_archive(r: RunData, dest: Path, rollout: tuple[np.ndarray, float] | None) -> None:
    """Copy a run's metrics and markers (and its final rollout) to ``dest``; each file written atomically."""
    if Path(r.dir).resolve() == dest.resolve():
        return
    atomic_write_bytes(dest / "metrics.csv", (Path(r.dir) / "metrics.csv").read_bytes())
    info_path = Path(r.dir) / "run_info.json"
    info = read_json(info_path) if info_path.is_file() else {
        "task": r.task, "variant": r.variant, "algo": r.algo, "seed": r.seed,
        "overrides": {k: v for k, v in (("hl_warmup_steps", r.warmup_steps), ("total_steps", r.planned_steps))
                      if v is not None}}
    info["pipeline"] = r.pipeline
    atomic_write_json(dest / "run_info.json", info)
    if r.done is not None:
        atomic_write_json(dest / DONE_NAME, r.done)
    elif (dest / DONE_NAME).is_file():
        (dest / DONE_NAME).unlink()
    if rollout is not None:
        tmp = dest / (ROLLOUT_NAME + ".tmp.npz")
        np.savez_compressed(tmp, xy=rollout[0], ret=np.float64(rollout[1]), env_steps=np.int64(r.last_step()))
        os.replace(tmp, dest / ROLLOUT_NAME)
    elif (dest / ROLLOUT_NAME).is_file() and archived_rollout(dest, r.last_step()) is None:
        (dest / ROLLOUT_NAME).unlink()  # the rollout of an earlier state of the run


def archived_rollout(run_dir: Path, env_steps: int) -> tuple[np.ndarray, float] | None:
    """(xy, return) from ``final_rollout.npz`` if it was rolled out at ``env_steps`` (the run's last step)."""
    path = Path(run_dir) / ROLLOUT_NAME
    if not path.is_file():
        return None
    with np.load(path) as f:
        if int(f["env_steps"]) != env_steps:
            return None
        return np.asarray(f["xy"]), float(f["ret"])


def group(runs: Sequence[RunData]) -> dict[tuple[str, str, str], list[RunData]]:
    """(task, variant, pipeline) -> runs over seeds."""
    out: dict = defaultdict(list)
    for r in runs:
        out[(r.task, r.variant, r.pipeline)].append(r)
    return {k: sorted(v, key=lambda r: r.seed) for k, v in sorted(out.items())}


def label(variant: str, pipeline: str = "in-process") -> str:
    base = LABELS.get(variant, variant)
    return base if pipeline == "in-process" else f"{base} [{pipeline}]"


# ----------------------------------------------------------------------------------------------------
# Learning curves
# ----------------------------------------------------------------------------------------------------
def seed_band(runs: Sequence[RunData], key: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(steps, mean, min, max) over seeds at each logged step (finite values only)."""
    at: dict[float, list[float]] = defaultdict(list)
    for r in runs:
        for s, v in zip(*r.series(key)):
            if math.isfinite(v):
                at[float(s)].append(float(v))
    steps = np.array(sorted(at))
    vals = [at[s] for s in steps]
    return (steps, np.array([np.mean(v) for v in vals]), np.array([np.min(v) for v in vals]),
            np.array([np.max(v) for v in vals]))


def on_evaluation_grid(band: tuple, grid: np.ndarray) -> tuple[np.ndarray, ...]:
    """A ``seed_band`` of a metric that only some evaluations log (time to goal: those that reached the
    goal) on every evaluation step of ``grid``, NaN where no seed logged it: the plotted line breaks over
    the evaluations that missed instead of joining the hits on either side of them."""
    steps, *values = band
    grid = np.union1d(np.asarray(grid, float), steps)
    index = {float(s): i for i, s in enumerate(steps)}
    take = np.array([index.get(float(g), -1) for g in grid])
    return (grid, *[np.where(take >= 0, np.asarray(v, float)[np.maximum(take, 0)], np.nan) for v in values])


CURVE_PANELS = (("eval/return", "evaluation return"), ("eval/time_to_goal", "evaluation time to goal (steps)"),
                ("episode/return", "training episode return"))


def kilo_steps(x: float, _pos=None) -> str:
    """An env-step axis tick: 250000 -> "250k" (matplotlib FuncFormatter)."""
    return f"{x / 1000:g}k" if x else "0"


def plot_curves(groups: dict, task: str, path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from matplotlib.ticker import FuncFormatter

    warmups = sorted({r.warmup_steps for (t, _, _), runs in groups.items() if t == task for r in runs
                      if r.warmup_steps})
    colour = variant_colours(groups, task)
    fig, axes = plt.subplots(1, len(CURVE_PANELS), figsize=(5.2 * len(CURVE_PANELS), 3.8))
    for ax, (key, name) in zip(axes, CURVE_PANELS):
        ax.xaxis.set_major_formatter(FuncFormatter(kilo_steps))
        drawn = 0
        for (t, variant, pipe), runs in groups.items():
            if t != task:
                continue
            steps, mean, lo, hi = seed_band(runs, key)
            if key == "eval/time_to_goal" and len(steps):  # broken where no seed's evaluation reached the goal
                steps, mean, lo, hi = on_evaluation_grid((steps, mean, lo, hi), seed_band(runs, "eval/return")[0])
            style = "-o" if pipe == "in-process" else "--s"  # e.g. the ros-graph twin of a row, dashed
            if not len(steps):
                ax.plot([], [], style, color=colour[variant], label=f"{label(variant, pipe)} (never)")
                continue
            drawn += 1
            ax.plot(steps, mean, style, color=colour[variant], ms=3, lw=1.5, label=f"{label(variant, pipe)} (n={len(runs)})")
            ax.fill_between(steps, lo, hi, where=np.isfinite(mean), color=colour[variant], alpha=0.2, lw=0)
        for i, w in enumerate(warmups if drawn else ()):  # the joint phase of Skill-Critic / ReSkill starts here
            ax.axvline(w, color="0.5", ls="--", lw=1, label="end of HL warm-up" if i == 0 else None)
        ax.set_xlabel("env steps")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
        if key == "eval/time_to_goal":
            ax.set_title("only evaluations that reached the goal", fontsize=8)
            if not drawn:  # an empty panel with a meaningless axis would look like a plotting error
                ax.text(0.5, 0.5, "no evaluation reached the goal", ha="center", va="center",
                        transform=ax.transAxes, fontsize=10, color="0.4")
                ax.set_xticks([]), ax.set_yticks([])
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{title}: {task} (mean over seeds, shaded min-max)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# The HL's side of a run (issue 6's cause hunt): does the temperature collapse before the first reward,
# how far does the HL go from the skill prior, and does its critic grow on unrewarded data?
HL_PANELS = (("episode/success", "training episodes at the goal\n(share of the last {n})", "linear"),
             ("hl/alpha", "alpha_z", "log"), ("hl/kl", "KL_z to the skill prior (nats)", "log"),
             ("hl/q", "Q^z (batch mean; symlog: linear within +-{linthresh:g})", "symlog"))
SUCCESS_WINDOW = 10  # training episodes in the moving share of HL_PANELS' first panel
# symlog panels: Q^z spans 1 to 1e5 across runs (a diverged critic) and goes negative (alpha_z KL_z)
SYMLOG_LINTHRESH = 10.0


def moving_share(values: np.ndarray, window: int) -> np.ndarray:
    """The share of the last ``window`` values (fewer at the start) that are > 0."""
    hit = np.cumsum(np.r_[0.0, (np.asarray(values) > 0).astype(float)])
    i = np.arange(1, len(values) + 1)
    lo = np.maximum(0, i - window)
    return (hit[i] - hit[lo]) / (i - lo)


def plot_hl_dynamics(groups: dict, task: str, out_dir: Path, title: str) -> list[Path]:
    """One PNG per seed with the HL's metrics of every hierarchical run of ``task`` against env steps:
    goal-reaching share of the training episodes, alpha_z, KL_z and Q^z (``HL_PANELS``). A fork shares
    its source's curves up to the fork point (its metrics.csv starts with the source's rows)."""
    return plot_dynamics(groups, task, out_dir / f"hl_{task}", f"{title}: {task}",
                         "the HL's temperature, divergence and value (dashed: end of HL warm-up)", HL_PANELS,
                         lambda r: len(r.series("hl/alpha")[0]) > 0)  # hierarchical runs only


# The LL's side (the paper's Fig. 7c, right: the LL's actual divergence from the action prior against its
# target delta_a): how far the fine-tuned LL moves from the decoder, at what temperature, and its critic.
LL_PANELS = (HL_PANELS[0], ("ll/alpha", "alpha_a", "log"),
             ("ll/kl", "KL_a to the action prior (nats)", "log"),
             ("ll/q", "Q^a (batch mean; symlog: linear within +-{linthresh:g})", "symlog"))
# Runs with a uniform LL prior (the entropy ablation) and ReSkill's residual record log pi_a, not KL_a
LL_LOG_PI_PANEL = ("ll/log_pi", "log pi_a (uniform prior: the entropy term)", "linear")


def plot_ll_dynamics(groups: dict, task: str, out_dir: Path, title: str) -> list[Path]:
    """One PNG per seed with the LL's metrics of every run of ``task`` whose LL learns after a warm-up
    (Skill-Critic, ReSkill): goal-reaching share, alpha_a, KL_a with each run's target delta_a, Q^a
    (``LL_PANELS``), and log pi_a where a run logs it. SPiRL (no LL learner) and the flat algorithms
    are left out."""
    def learns(r: RunData) -> bool:
        return r.algo in WARMUP_ALGOS and len(r.series("ll/alpha")[0]) > 0

    def targets(r: RunData) -> dict:
        delta_a = run_setting(r, "delta_a") if len(r.series("ll/kl")[0]) else None
        return {"ll/kl": float(delta_a)} if delta_a is not None else {}

    return plot_dynamics(groups, task, out_dir / f"ll_{task}", f"{title}: {task}",
                         "the LL's temperature, divergence from the action prior and value (dotted: delta_a; "
                         "dashed: end of HL warm-up)",
                         LL_PANELS, learns, extra_panel=LL_LOG_PI_PANEL, targets=targets, from_warmup=True)


def plot_dynamics(groups: dict, task: str, stem: Path, title: str, subtitle: str, panels: Sequence[tuple],
                  chosen: Callable[[RunData], bool], extra_panel: tuple | None = None,
                  targets: Callable[[RunData], dict] | None = None, from_warmup: bool = False) -> list[Path]:
    """``<stem>_s<seed>.png`` per seed: ``panels`` ((metric, axis label, scale), the first the moving
    goal share) over the runs of ``task`` that ``chosen`` keeps. ``extra_panel`` is drawn when a run
    logs its metric; ``targets(run)`` maps a metric to a value drawn as a dotted line in the run's colour.
    Every panel spans the same steps: all of the runs', or with ``from_warmup`` from the earliest warm-up
    end on (the metrics of a learner that starts there)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from matplotlib.ticker import FuncFormatter

    by_seed: dict[int, list[tuple[str, str, RunData]]] = defaultdict(list)
    for (t, variant, pipe), runs in groups.items():
        if t == task:
            for r in runs:
                if chosen(r):
                    by_seed[r.seed].append((variant, pipe, r))
    colour = variant_colours(groups, task)
    paths = []
    for seed, items in sorted(by_seed.items()):
        shown = list(panels)
        if extra_panel is not None and any(len(r.series(extra_panel[0])[0]) for _, _, r in items):
            shown.append(extra_panel)
        aims = {id(r): targets(r) if targets else {} for _, _, r in items}  # once per run: it reads params files
        cols = 2 if len(shown) <= 4 else 3
        fig, axes = plt.subplots(2, cols, figsize=(5.75 * cols, 7.2))
        axes = axes.ravel()
        for ax in axes[len(shown):]:
            ax.axis("off")
        for ax, (key, name, scale) in zip(axes, shown):
            ax.xaxis.set_major_formatter(FuncFormatter(kilo_steps))
            drawn = 0
            for variant, pipe, r in sorted(items, key=lambda x: x[0]):
                steps, v = r.series(key)
                if key == "episode/success":
                    v = moving_share(v, SUCCESS_WINDOW)
                elif scale == "log":
                    keep = v > 0  # KL 0 at a policy equal to its prior: nothing to draw on a log axis
                    steps, v = steps[keep], v[keep]
                style = "-" if pipe == "in-process" else "--"
                ax.plot(steps, v, style, color=colour[variant], lw=1.2, label=label(variant, pipe))
                drawn += len(steps) > 0
                target = aims[id(r)].get(key)
                if target is not None and target > 0 and len(steps):
                    ax.axhline(target, color=colour[variant], ls=":", lw=1.2)
            for w in sorted({r.warmup_steps for _, _, r in items if r.warmup_steps}):
                ax.axvline(w, color="0.5", ls="--", lw=1)
            if drawn:  # a log axis over nothing (e.g. no KL_a: a uniform LL prior) cannot be drawn
                ax.set_yscale(scale, **({"linthresh": SYMLOG_LINTHRESH} if scale == "symlog" else {}))
            else:
                ax.text(0.5, 0.5, "not logged by these runs", ha="center", va="center", transform=ax.transAxes,
                        fontsize=10, color="0.4")
            ax.set_xlabel("env steps")
            ax.set_ylabel(name.format(n=SUCCESS_WINDOW, linthresh=SYMLOG_LINTHRESH))
            ax.grid(alpha=0.3)
        last = max((r.last_step() for _, _, r in items), default=0)
        warmups = [r.warmup_steps for _, _, r in items if r.warmup_steps]
        first = min(warmups) if from_warmup and warmups and min(warmups) < last else 0
        if last > first:
            for ax in axes[:len(shown)]:
                ax.set_xlim(first - 0.03 * (last - first), last + 0.03 * (last - first))
        axes[0].set_ylim(-0.05, 1.05)
        axes[0].legend(fontsize=8)
        fig.suptitle(f"{title}, seed {seed}\n{subtitle}")
        fig.tight_layout()
        path = stem.parent / f"{stem.name}_s{seed}.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths


def run_setting(r: RunData, name: str):
    """The trainer parameter ``name`` a run ran with, resolved from its recorded command as train_main
    resolves it (params/trainer.yaml, then the command's --params-file overlays, then its --set values);
    None where the run recorded no command or it no longer resolves (a parameter renamed since)."""
    if not r.command:
        return None
    from skill_critic_ros.config import ParamError, parse_ros_args, resolve
    from skill_critic_ros.core.algo import NODE, TRAINER_SCHEMA

    argv = [str(t) for t in r.command]
    if "skill_critic_ros.train_main" in argv:
        argv = argv[argv.index("skill_critic_ros.train_main") + 1:]
    try:
        files, overrides, _ = parse_ros_args(argv)
        # a command recorded on another machine or checkout: its overlay by its path in this repository
        files = [f if Path(f).is_file() else str(ROOT / "params" / "tasks" / Path(f).name) for f in files]
        return resolve(NODE, TRAINER_SCHEMA, files, overrides).get(name)
    except (ParamError, ValueError, OSError):
        return None


# ----------------------------------------------------------------------------------------------------
# Trajectories of the final policies
# ----------------------------------------------------------------------------------------------------
def final_agent(checkpoint: Path):
    """(state, AlgoConfig, task env, Agent with the learner's newest weights) of a run's ``checkpoint.pt``."""
    import torch

    from skill_critic_ros.core.algo import Agent, AlgoConfig
    from skill_critic_ros.core.io import safe_torch_load
    from skill_critic_ros.core.runner import load_skill_model, make_task_env

    torch.set_num_threads(1)
    state = safe_torch_load(checkpoint)
    cfg = AlgoConfig.from_saved(state["config"])
    env = make_task_env(cfg)
    agent = Agent.build(cfg, env.spec, load_skill_model(cfg, env.spec), cfg.seed)
    agent.load_state_dict(state["learner"]["agent"])  # the learner's newest weights, as evaluate() uses
    return state, cfg, env, agent


class PositionTrace:
    """An environment that keeps each episode's positions (observation entries 0 and 1: world x, y)."""

    def __init__(self, env) -> None:
        self.env, self.episodes = env, []

    def reset(self, **kw):
        obs, info = self.env.reset(**kw)
        self.episodes.append([np.array(obs[:2])])
        return obs, info

    def step(self, action):
        out = self.env.step(action)
        self.episodes[-1].append(np.array(out[0][:2]))
        return out

    def __getattr__(self, name):
        return getattr(self.env, name)


def final_policy_trajectory(run_dir: Path) -> tuple[np.ndarray, float]:
    """Deterministic rollout of the final policy of a run from evaluation episode 0: (xy (T+1, 2), return)."""
    from skill_critic_ros.core.runner import evaluation_rollouts

    _, cfg, env, agent = final_agent(Path(run_dir) / "checkpoint.pt")
    traced = PositionTrace(env)
    (episode,) = evaluation_rollouts(agent, traced, 1, cfg.seed)
    env.close()
    return np.asarray(traced.episodes[0]), episode.ret


@functools.lru_cache(maxsize=None)
def goal_radius(task: str) -> float:
    """The task's goal radius (m), as its environment defines it (the trainer cannot change it)."""
    from sim_bridge.registry import make_env

    env = make_env(task)
    try:
        return float(env.goal_radius)
    finally:
        env.close()


DIAGONAL_WINDOW = 10  # env steps (0.1 s at the mazes' 0.01 s step) per displacement
DIAGONAL_MIN_DISTANCE = 0.05  # m per window (0.5 m/s): slower windows (stops, turns) have no heading


def diagonal_share(xy: np.ndarray, window: int = DIAGONAL_WINDOW, min_distance: float = DIAGONAL_MIN_DISTANCE) -> float:
    """Share of the distance travelled on a diagonal heading (paper Fig. 4: Skill-Critic's diagonal segments).

    Over every window of ``window`` steps, the displacement's angle to its nearest axis (0-45 degrees) is
    taken; a window is diagonal when that angle is above 22.5 degrees (nearer a diagonal than an axis).
    Returns the diagonal windows' distance over the distance of all windows that move at least
    ``min_distance``; NaN if none does. Right-angle motion (the demonstrations' planner) gives ~0.
    """
    xy = np.asarray(xy, np.float64)
    if len(xy) <= window:
        return math.nan
    d = xy[window:] - xy[:-window]
    dist = np.linalg.norm(d, axis=1)
    moving = dist >= min_distance
    if not moving.any():
        return math.nan
    ang = np.degrees(np.arctan2(np.abs(d[:, 1]), np.abs(d[:, 0])))  # 0..90
    diagonal = moving & (np.minimum(ang, 90.0 - ang) > 22.5)
    return float(dist[diagonal].sum() / dist[moving].sum())


def command_paths(runs: Sequence[RunData], name: str) -> set[Path]:
    """The paths the runs' commands set for trainer parameter ``name`` (run_info.json: --set name=...)."""
    paths = {Path(str(tok).split("=", 1)[1]) for r in runs for tok in (r.command or [])
             if str(tok).startswith(f"{name}=")}
    return {d if d.is_absolute() else ROOT / d for d in paths}


STAGE1_KEYS = ("dataset_fingerprint", "skill_weights_sha256")  # what identifies a Stage 1 across rebuilds


def dataset_fingerprint(path: Path) -> str:
    """``Dataset.fingerprint`` of a demonstrations file: every array, not the file, whose ``created``
    attribute differs on every rebuild."""
    from sim_bridge.dataset import load_dataset

    return load_dataset(path).fingerprint()


def one_stage1_file(paths: set[Path], digest: Callable[[Path], str]) -> tuple[Path, str] | None:
    """The file the runs' commands name for one Stage 1 product, and its content digest, or None when they
    name none, a missing file, or files of other contents. Several paths are one file when they hold the same
    content: runs of one Stage 1 made under two roots name it by two paths (the harness links or copies a
    pinned build into each root). The first path in sorted order stands for them."""
    found = sorted(paths)
    if not found or not all(p.is_file() for p in found):
        return None
    digests = {p.resolve(): None for p in found}  # a symlink is digested once, with its target
    for target in digests:
        digests[target] = digest(target)
    return (found[0], digests[found[0].resolve()]) if len(set(digests.values())) == 1 else None


def stage1_fingerprint(runs: Sequence[RunData], dataset: tuple[Path, str]) -> dict[str, str]:
    """Content hashes of the demonstrations (``one_stage1_file(..., dataset_fingerprint)``) and of the Stage 1
    model the runs name, so that a Stage 1 rebuilt in a later session (runs/ is not kept) can be checked to
    be the one the archived runs used."""
    out = {"dataset_fingerprint": dataset[1]}
    if (skills := one_stage1_file(command_paths(runs, "skill_checkpoint"), skill_weights_sha256)) is not None:
        out["skill_checkpoint"] = os.path.relpath(skills[0], ROOT)
        out["skill_weights_sha256"] = skills[1]
    return out


def stage1_mismatch(archived: dict, current: dict) -> list[str]:
    """The fingerprints that differ between an archive's Stage 1 and the one in runs/ (those both record)."""
    return [k for k in STAGE1_KEYS if k in archived and k in current and archived[k] != current[k]]


def demo_diagonal_share(dataset_path: Path, episodes: int = 200) -> float:
    """``diagonal_share`` over the first ``episodes`` demonstrations of a Stage 1 dataset (distance-weighted)."""
    from sim_bridge.dataset import load_dataset

    ds = load_dataset(dataset_path)
    shares, lengths = [], []
    for start, n in list(zip(ds.episode_starts, ds.episode_lengths))[:episodes]:
        xy = ds.observations[start:start + n, :2]
        share = diagonal_share(xy)
        if math.isfinite(share):
            shares.append(share)
            lengths.append(float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()))
    return float(np.average(shares, weights=lengths)) if shares else math.nan


def variant_colours(groups: dict, task: str) -> dict[str, str]:
    """The colour of each variant of ``task``: COLOURS for the algorithms' own names, spare colours for
    the others, so a variant looks the same in the curves and the trajectory plots of every report. No two
    variants of a task share a colour while there are colours left (the spare ones, then the algorithms'
    colours that no variant of the task is named for); only past that do they repeat."""
    variants = sorted({v for (t, v, _) in groups if t == task})
    fixed = {v: COLOURS[v] for v in variants if v in COLOURS}
    palette = [c for c in (*SPARE_COLOURS, *COLOURS.values()) if c not in fixed.values()]
    others = [v for v in variants if v not in fixed]
    return {**fixed, **{v: palette[i % len(palette)] for i, v in enumerate(others)}}


def plot_trajectories(groups: dict, task: str, variants: Sequence[str], out_dir: Path,
                      rollouts: list | None = None, trajectories: dict | None = None) -> list[Path]:
    """One PNG per seed with the final policies of ``variants``; appends (task, label, seed, return,
    closest distance to the goal centre, diagonal share) to ``rollouts`` and stores each run's
    (xy, return) in ``trajectories`` under its ``run_key``."""
    from sim_bridge.maze.layout import builtin_layout, builtin_layout_names
    from sim_bridge.maze.plot import plot_layout

    if task not in builtin_layout_names():
        return []
    layout = builtin_layout(task)
    # a run's final policy is rolled out from its checkpoint, or (runs/ gone) taken from the archive
    by_seed: dict[int, list[tuple[str, RunData, tuple | None]]] = defaultdict(list)
    for (t, variant, pipe), runs in groups.items():
        if t == task and variant in variants:
            for r in runs:
                kept = None if (r.dir / "checkpoint.pt").is_file() else archived_rollout(r.dir, r.last_step())
                if kept is not None or (r.dir / "checkpoint.pt").is_file():
                    by_seed[r.seed].append((label(variant, pipe), r, kept))
    paths = []
    colour = variant_colours(groups, task)
    for seed, items in sorted(by_seed.items()):
        trajs, labels, colours = [], [], []
        for name, r, kept in sorted(items, key=lambda x: variants.index(x[1].variant) if x[1].variant in variants else 0):
            xy, ret = kept if kept is not None else final_policy_trajectory(r.dir)
            if trajectories is not None:
                trajectories[run_key(r)] = (xy, ret)
            to_goal = np.linalg.norm(xy - layout.cell_to_xy(layout.goal)[None, :2], axis=1)
            closest = float(np.min(to_goal))
            arrived = np.nonzero(to_goal <= goal_radius(task))[0]
            diag = diagonal_share(xy[: arrived[0] + 1] if len(arrived) else xy)  # the way there, not the stay
            trajs.append(xy)
            colours.append(colour[r.variant])
            labels.append(f"{name}, return {ret:.0f}, closest {closest:.1f} m to goal, diagonal {100 * diag:.0f} %")
            if rollouts is not None:
                rollouts.append((task, name, seed, ret, closest, diag))
        paths.append(plot_layout(layout, trajs, labels, out_dir / f"trajectories_{task}_s{seed}.png",
                                 title=f"{task}: final deterministic policies, seed {seed}",
                                 goal_radius=goal_radius(task), colours=colours))
    return paths


# ----------------------------------------------------------------------------------------------------
# Table
# ----------------------------------------------------------------------------------------------------
def mean_std(values: Sequence[float], fmt: str = "{:.1f}") -> str:
    v = [x for x in values if math.isfinite(x)]
    if not v:
        return "-"
    return fmt.format(np.mean(v)) + (f" ± {fmt.format(np.std(v))}" if len(v) > 1 else "")


TAIL_FRACTION = 0.1  # "last 10 %": at xlong the evaluations at 925k, 950k, 975k and 1M


def tail_mean(r: RunData, key: str, frac: float = TAIL_FRACTION) -> float:
    """Mean of a metric over the last ``frac`` of the run's steps (a steadier final return than the last
    evaluation alone, whose few deterministic episodes can swing from the goal to nothing in one interval)."""
    s, v = r.series(key)
    if not len(s):
        return math.nan
    return float(np.mean(v[s > (1.0 - frac) * r.last_step()]))


def summarize(runs: Sequence[RunData]) -> dict[str, str]:
    """One table row: means (± std) over seeds of the final evaluation and of the run statistics."""
    n = len(runs)
    ttg = [r.last("eval/time_to_goal") for r in runs]
    first = [r.first_success_step() for r in runs]
    reached = [x for x in first if math.isfinite(x)]
    steps = sorted({r.last_step() for r in runs})
    train_last = []
    for r in runs:
        _, v = r.series("episode/return")
        if len(v):
            train_last.append(float(np.mean(v[-5:])))
    walls = [w for w in (r.wall_seconds() for r in runs) if math.isfinite(w)]
    return {
        "seeds": ",".join(str(r.seed) for r in runs),
        "env steps": "/".join(str(s) for s in steps),
        "final eval return": mean_std([r.last("eval/return") for r in runs]),
        "eval return (last 10 %)": mean_std([tail_mean(r, "eval/return") for r in runs]),
        "final eval success": mean_std([r.last("eval/success") for r in runs], "{:.2f}"),
        "eval time to goal": (mean_std(ttg, "{:.0f}") + f" ({sum(math.isfinite(x) for x in ttg)}/{n})"),
        "train return (last 5 ep.)": mean_std(train_last),
        "steps to first success": (f"{np.median(reached):.0f} median ({len(reached)}/{n})" if reached
                                   else f"never (0/{n})"),
        "wall-clock per run": fmt_time(float(np.mean(walls)) if walls else math.nan),
    }


def phase_counts(r: RunData, edges: Sequence[int]) -> list[str]:
    """'reached/episodes' of the training episodes that ended in each interval (edges[i], edges[i+1]]."""
    s, v = r.series("episode/success")
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = v[(s > lo) & (s <= hi)]
        out.append(f"{int(np.sum(sel > 0))}/{len(sel)}")
    return out


def phase_table(groups: dict, budget_def: dict | None) -> list[str]:
    """Per run: the training episodes that reached the goal in each quarter of the budget (a final
    evaluation of a few episodes swings widely; this shows when a method found the goal and whether it
    kept it), and the LL's divergence and temperature at the last update (algorithms with an LL update).
    The quarters are those of the budget's total_steps, or of the longest run (its done.json's total_steps,
    else its last logged step) where one is longer: a variant with its own schedule, e.g. an extended
    warm-up."""
    runs = sorted((r for rs in groups.values() for r in rs), key=lambda r: (r.task, label(r.variant), r.pipeline, r.seed))
    runs = [r for r in runs if len(r.series("episode/success")[0])]
    if not runs:
        return []
    total = max(int((budget_def or {}).get("trainer", {}).get("total_steps") or 0),
                *(int((r.done or {}).get("total_steps") or r.last_step()) for r in runs))
    edges = [round(total * i / 4) for i in range(5)]
    heads = [f"{fmt_steps(lo)}-{fmt_steps(hi)}" for lo, hi in zip(edges[:-1], edges[1:])]
    lines = ["Training episodes that reached the goal, per quarter of the budget (reached/episodes), the first "
             "success, and at the last update the LL's divergence with its temperature: KL to the action prior "
             "and alpha_a (Skill-Critic), or log pi and the SAC alpha (the flat algorithms, ReSkill's residual, "
             "the uniform-prior ablation); and the final eval return beside the mean of the evaluations in the last "
             "10 % of the steps:", "",
             "| task | variant | pipeline | seed | " + " | ".join(heads)
             + " | first success | LL divergence / alpha | eval return: final / last 10 % |",
             "|" + "---|" * (len(heads) + 7)]
    for r in runs:
        first = r.first_success_step()
        alpha = r.last("ll/alpha")
        kl, log_pi = r.last("ll/kl"), r.last("ll/log_pi")
        ll = ("-" if not math.isfinite(alpha) else f"KL {kl:.2f} / {alpha:.3g}" if math.isfinite(kl)
              else f"log pi {log_pi:.2f} / {alpha:.3g}" if math.isfinite(log_pi) else "-")
        lines.append(f"| {r.task} | {label(r.variant)} | {r.pipeline} | {r.seed} | " + " | ".join(phase_counts(r, edges))
                     + f" | {fmt_steps(first) if math.isfinite(first) else 'never'} | {ll} | "
                     + f"{mean_std([r.last('eval/return')], '{:.0f}')} / "
                     + f"{mean_std([tail_mean(r, 'eval/return')], '{:.0f}')} |")
    return lines + [""]


def fmt_steps(n: float) -> str:
    """200000 -> '200k', 1500000 -> '1.5M', 46123 -> '46k'."""
    n = float(n)
    if n >= 1e6:
        return f"{n / 1e6:.3g}M"
    return f"{n / 1e3:.0f}k" if n >= 1e3 else f"{n:.0f}"


def machines_line(runs: Sequence[RunData]) -> str:
    """Where the runs ran: the machine each run's run_info.json records (since 2026-12-18). Older runs name
    none, and the machine this report runs on need not be theirs (an archive is reported on any machine)."""
    counts: dict[str, int] = defaultdict(int)
    for r in runs:
        counts[r.machine] += 1
    named = [f"{m} ({n} run{'s' if n > 1 else ''})" for m, n in sorted(counts.items()) if m]
    if "" in counts:
        named.append(f"not recorded ({counts['']} run{'s' if counts[''] > 1 else ''}, made before run_info.json "
                     f"named the machine; this report ran on {machine()})")
    return f"Machine{'s' if len(named) > 1 else ''}: " + "; ".join(named) + ". All shared with other work."


def unfinished_table(runs: Sequence[RunData], included: bool) -> list[str]:
    """The runs stopped before their total_steps: how far each got and what it had shown by then."""
    if not runs:
        return []
    where = ("reported above as if finished (`--include-unfinished`): their last evaluation is not a final "
             "policy's" if included else "left out of the table and figures above until they finish (`report.py "
             "--include-unfinished` reports them anyway); their metrics are archived")
    lines = [f"Unfinished runs, stopped before their total_steps with no done.json, {where}:", "",
             "| task | variant | pipeline | seed | env steps / planned | training episodes at the goal "
             "| evaluations above 0 | last eval return |", "|---|---|---|---|---|---|---|---|"]
    for r in runs:
        _, ev = r.series("eval/return")
        lines.append(f"| {r.task} | {label(r.variant)} | {r.pipeline} | {r.seed} | {r.last_step()}/{r.planned_steps} "
                     f"| {phase_counts(r, [0, r.last_step()])[0]} | {int(np.sum(ev > 0))}/{len(ev)} "
                     f"| {mean_std([r.last('eval/return')], '{:.0f}')} |")
    return lines + [""]


def results_markdown(groups: dict, experiment: str, budget: str, budget_def: dict | None, figures: list[Path],
                     md_dir: Path, rollouts: Sequence[tuple] = (), demo_share: float = math.nan,
                     unfinished: Sequence[RunData] = (), unfinished_included: bool = False) -> str:
    cols = ["task", "variant", "pipeline", "seeds", "env steps", "final eval return", "eval return (last 10 %)",
            "final eval success", "eval time to goal", "train return (last 5 ep.)", "steps to first success",
            "wall-clock per run"]
    lines = [machines_line([r for runs in groups.values() for r in runs]), ""]
    if budget_def:
        lines += [f"Budget `{budget}`: `{json.dumps(budget_def, sort_keys=True)}`", ""]
    lines += ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for (task, variant, pipe), runs in groups.items():
        row = {"task": task, "variant": label(variant), "pipeline": pipe, **summarize(runs)}
        lines.append("| " + " | ".join(row[c] for c in cols) + " |")
    lines += ["", "Final eval = the last deterministic evaluation (the run's final policies, "
              "`eval_episodes` fixed episodes); success = fraction of those episodes that reached the goal; "
              "time to goal = first step within the goal radius, over the evaluations that reached it "
              "(k/n seeds); eval return (last 10 %) = the mean of the evaluations in the last tenth of the run's "
              "steps; steps to first success = env steps until any training episode or evaluation first "
              "reached the goal; wall-clock = the time of the run's own attempts as the harness recorded it "
              "(done.json), else the span of its metrics rows less the pauses in it (a fork made by hand "
              "begins with its source's rows, whose time then counts too); ± = std over seeds.", ""]
    lines += phase_table(groups, budget_def)
    lines += unfinished_table(unfinished, unfinished_included)
    if rollouts:
        lines += ["Final policies, one deterministic rollout from the evaluation start (trajectory plots): "
                  "return, the closest Euclidean distance to the goal centre (m; the goal radius is "
                  + "/".join(sorted({f"{goal_radius(t):g}" for t, *_ in rollouts})) + " m) and the "
                  "diagonal share: the fraction of the distance travelled on a heading nearer a diagonal than an "
                  f"axis, until the goal is first reached (over {DIAGONAL_WINDOW}-step windows; "
                  "`report.diagonal_share`)"
                  + (f"; the demonstrations score {100 * demo_share:.0f} %." if math.isfinite(demo_share) else "."),
                  "", "| task | variant | seed | return | closest to goal (m) | diagonal share |",
                  "|---|---|---|---|---|---|"]
        lines += [f"| {t} | {v} | {s} | {r:.0f} | {c:.1f} | {100 * d:.0f} % |" for t, v, s, r, c, d in rollouts] + [""]
    if figures:
        lines += ["Figures:", ""] + [f"- `{os.path.relpath(p, md_dir)}`" for p in figures] + [""]
    commands = [r.command for runs in groups.values() for r in runs if r.command]
    if commands:
        lines += ["Example run command (one per run; all in each run's `run_info.json`):", "", "```",
                  " ".join(str(c) for c in commands[0]).replace(str(ROOT) + "/", ""), "```"]
    return "\n".join(lines)


def replace_section(md_path: Path, key: str, body: str, heading: str) -> None:
    """Write ``body`` between this key's begin/end markers in ``md_path`` (appending them if absent)."""
    begin, end = f"<!-- report:{key} begin -->", f"<!-- report:{key} end -->"
    text = md_path.read_text() if md_path.is_file() else "# Benchmarks\n"
    block = f"{begin}\n{body}\n{end}"
    if begin in text and end in text:
        text = text[: text.index(begin)] + block + text[text.index(end) + len(end):]
    else:
        text = text.rstrip("\n") + f"\n\n{heading}\n\n{block}\n"
    atomic_write_bytes(md_path, text.encode())


# ----------------------------------------------------------------------------------------------------
# CLI
# ----------------------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="benchmarks/report.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--experiment", default="main", help="experiment name or YAML path (default main)")
    ap.add_argument("--budget", default="pilot")
    ap.add_argument("--root", default=str(DEFAULT_RUNS_ROOT))
    ap.add_argument("--out", help="figure/table folder (default benchmarks/results/<experiment>-<budget>)")
    ap.add_argument("--extra-run", action="append", default=[], metavar="DIR",
                    help="another run dir with metrics.csv (e.g. the trainer node's), labelled --extra-pipeline")
    ap.add_argument("--extra-pipeline", default=PIPELINE_GRAPH)
    ap.add_argument("--trajectory-variants", nargs="+",
                    help="variants whose final policies are drawn (default: spirl skill_critic for main, all else)")
    ap.add_argument("--no-trajectories", action="store_true")
    ap.add_argument("--benchmarks-md", default=str(ROOT / "BENCHMARKS.md"))
    ap.add_argument("--no-md", action="store_true", help="do not touch BENCHMARKS.md")
    ap.add_argument("--no-archive", action="store_true",
                    help=f"neither read nor write the run archive (<out>/{ARCHIVE_DIR}/)")
    ap.add_argument("--include-unfinished", action="store_true",
                    help="report runs stopped before their total_steps (no done.json) like finished ones; by "
                         "default they are archived and listed, but kept out of the table and figures")
    args = ap.parse_args(argv)

    from benchmarks.experiments import DefinitionError, load_experiment

    try:
        exp = load_experiment(args.experiment)
        name, budget_def = exp.name, exp.budgets.get(args.budget)
    except DefinitionError:
        name, budget_def = Path(args.experiment).stem, None
    exp_dir = Path(args.root).resolve() / name / args.budget
    out = Path(args.out) if args.out else ROOT / "benchmarks" / "results" / f"{name}-{args.budget}"
    archive = out / ARCHIVE_DIR
    live = find_runs(exp_dir) + [r for d in args.extra_run if (r := load_run(Path(d), args.extra_pipeline))]
    archived = [] if args.no_archive else [r for d in sorted(archive.glob("*/*/")) if (r := load_run(d))]
    runs = merge_runs(live, archived)
    if not runs:
        print(f"report: no runs with metrics.csv under {exp_dir}" + ("" if args.no_archive else f" or {archive}"),
              file=sys.stderr)
        return 2
    n_live = sum(any(r is x for x in live) for r in runs)
    print(f"report: {len(runs)} runs, {n_live} from {exp_dir}, {len(runs) - n_live} from the archive {archive}")
    # The Stage 1 the runs name, when it is in runs/: fingerprinted into the archive, and checked against the
    # archive's before runs from both enter one report
    stage1_path = out / STAGE1_NAME
    stage1_was = read_json(stage1_path) if stage1_path.is_file() and not args.no_archive else {}
    # An archive-only report keeps the archive's record: a Stage 1 now in runs/ may be a later rebuild
    named = one_stage1_file(command_paths(runs, "dataset"), dataset_fingerprint) if n_live else None
    dataset = named[0] if named is not None else None
    stage1_now = None
    if named is not None and not args.no_archive:
        stage1_now = {"dataset": os.path.relpath(dataset, ROOT), **stage1_fingerprint(runs, named)}
        if n_live < len(runs) and (bad := stage1_mismatch(stage1_was, stage1_now)):
            print(f"report: the Stage 1 in {stage1_now['dataset']} is not the one the archived runs in {archive} "
                  f"used ({', '.join(f'{k} {str(stage1_was[k])[:12]}... archived, {str(stage1_now[k])[:12]}... now' for k in bad)}); "
                  "not mixing their runs (--out elsewhere reports the new runs alone)", file=sys.stderr)
            return 2
        if n_live < len(runs) and not any(k in stage1_was for k in STAGE1_KEYS):
            print(f"report: warning: {stage1_path} predates the Stage 1 fingerprints; the archived runs cannot be "
                  f"checked to come from the Stage 1 in {stage1_now['dataset']}", file=sys.stderr)
    unfinished = sorted((r for r in runs if r.is_unfinished()), key=lambda r: (r.task, r.variant, r.pipeline, r.seed))
    if unfinished:
        print(f"report: {len(unfinished)} unfinished run{'s' if len(unfinished) > 1 else ''} "
              f"{'reported as if finished' if args.include_unfinished else 'left out of the table and figures'}: "
              + ", ".join(f"{r.variant}_s{r.seed} ({r.pipeline}, {r.last_step()}/{r.planned_steps} steps)"
                          for r in unfinished), file=sys.stderr)
    reported = runs if args.include_unfinished else [r for r in runs if not r.is_unfinished()]
    if not reported:
        print("report: every run is unfinished (--include-unfinished reports them anyway)", file=sys.stderr)
        return 2
    groups = group(reported)
    tasks = sorted({t for t, _, _ in groups})
    figures = [plot_curves(groups, t, out / f"curves_{t}.png", f"{name} ({args.budget})") for t in tasks]
    for t in tasks:
        figures += plot_hl_dynamics(groups, t, out, f"{name} ({args.budget})")
        figures += plot_ll_dynamics(groups, t, out, f"{name} ({args.budget})")
    rollouts: list = []
    trajectories: dict = {}
    if not args.no_trajectories:
        variants = args.trajectory_variants or (
            list(TRAJECTORY_VARIANTS) if name == "main" else sorted({v for _, v, _ in groups}))
        for t in tasks:
            figures += plot_trajectories(groups, t, variants, out, rollouts, trajectories)
    md_path = Path(args.benchmarks_md)
    demo_share = math.nan
    if rollouts:  # the right-angle baseline: the Stage 1 demonstrations these runs were pretrained from
        if dataset is not None:
            demo_share = demo_diagonal_share(dataset)
            if stage1_now is not None:
                stage1_now["demo_diagonal_share"] = demo_share
        elif stage1_was.get("demo_diagonal_share") is not None:  # the dataset is gone with runs/: its number is kept
            demo_share = float(stage1_was["demo_diagonal_share"])
    if stage1_now is not None:
        if "demo_diagonal_share" not in stage1_now and "demo_diagonal_share" in stage1_was \
                and not stage1_mismatch(stage1_was, stage1_now):
            stage1_now["demo_diagonal_share"] = stage1_was["demo_diagonal_share"]  # of the same demonstrations
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_json(stage1_path, stage1_now)
    if not args.no_archive:
        for r in runs:
            write_archive(r, archive_path(archive, r), trajectories.get(run_key(r)))
    body = results_markdown(groups, name, args.budget, budget_def, figures, md_path.parent, rollouts, demo_share,
                            unfinished, args.include_unfinished)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.md").write_text(body + "\n")
    if not args.no_md:
        replace_section(md_path, f"{name}:{args.budget}", body, f"## Results: {name}, budget {args.budget}")
    print(body)
    for p in figures:
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
