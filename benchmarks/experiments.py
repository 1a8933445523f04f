"""Experiment harness for the paper's maze results: Stage 1 once, then many Stage 2 runs, resumable.

    .venv/bin/python benchmarks/experiments.py run main --budget pilot --workers 2 --seeds 0 1 2
    .venv/bin/python benchmarks/experiments.py run ablations --budget pilot
    .venv/bin/python benchmarks/experiments.py status main --budget pilot
    .venv/bin/python benchmarks/report.py --experiment main --budget pilot

An experiment (``benchmarks/experiments/<name>.yaml``) is a list of variants (task, algorithm, trainer
overrides) x seeds; a budget (``budgets.yaml``) fixes the Stage 1 data/epochs and the Stage 2 schedule.
Every variant of every experiment at one budget fine-tunes from ONE Stage 1 checkpoint, made once
(``<root>/stage1/<budget>/``: ``demos.h5`` by ``python -m sim_bridge.demos``, ``pretrain/skills.pt`` by
``python -m skill_critic_ros.pretrain_main``) and reused. A budget with ``stage1: <other budget>``
uses that budget's Stage 1 instead of making its own (a longer Stage 2 on the same skills).
``--stage1-skills <skills.pt>`` pins the skill checkpoint instead of pretraining (an archived build, so
that the seeds of one build can be run in several sessions; the demonstrations are collected as usual
and checked against the checkpoint's record of them). ``--stage1-demos <demos.h5>`` pins the
demonstrations instead of collecting them (linked into the root; their recorded collection settings are
checked against the budget's), so a pinned build at the paper's 85k demonstrations starts at once.

Each Stage 2 run is a subprocess of the train CLI (``python -m skill_critic_ros.train_main``, the
in-process runner), so a crash of one run does not stop the others; ``--workers`` of them run at once
(one core each: ``num_threads=1``). Layout of a run directory
``<root>/<experiment>/<budget>/<task>/<variant>_s<seed>/``:

    metrics.csv, events.*, checkpoint.pt   written by the runner
    train.log                              the run's stdout/stderr (appended per attempt)
    run_info.json                          experiment, budget, task, variant, algo, seed, pipeline, command,
                                           machine (CPU model, cores, kernel)
    attempts.jsonl                         one line per attempt: start step, seconds, exit status, machine
    attempt_current.json                   the running attempt's heartbeat (start, pid, last update), every
                                           HEARTBEAT_S; a harness killed outright leaves it, and the next
                                           invocation turns it into that attempt's line (``lost``: true)
    done.json                              written atomically after the final checkpoint was verified

Forks: a variant with ``fork_from: <variant>`` (skill_critic) starts at that variant's warm-up checkpoint
of the same seed (``train_main --fork-from``; the source sets ``warmup_checkpoint: true``) with its own LL
settings; a spirl variant forked so continues the warm-up with its HL alone (a SPiRL run from step 0, bit
for bit), and a reskill variant with its HL and a fresh residual LL (a ReSkill run from step 0, bit for
bit). A skill_critic fork with a longer ``hl_warmup_steps`` extends its source's warm-up, and may be
a source itself (SPiRL continuing the extended warm-up). Sources are planned with their forks and run
first; a fork waits until its fork point exists. A source that was not asked for (``--variants`` names
its fork only) runs to its fork point and no further -- its warm-up checkpoint is all the fork needs --
and is left there, unfinished, to be continued when it is asked for itself. (Every run ends with an
evaluation; where the warm-up end is no evaluation point, the source's metrics, and so its forks', hold
that one extra evaluation row at the fork point.)

Archiving: ``run --archive OUT`` copies every run's metrics.csv, run_info.json and done.json into the
run archive of ``report.py --out OUT`` (``OUT/runs/``) at every progress line (``RunArchive``), so they
outlive ``runs/``, which a machine takes with it.

Resuming: invoking the same command again skips runs whose ``done.json`` matches the budget's
``total_steps``, and continues every other run from its ``checkpoint.pt`` (``resume: true``); a run
without a checkpoint restarts from scratch (its partial metrics are removed first, so no step is
logged twice). Ctrl-C stops the children (SIGINT, then SIGKILL after a deadline); their last periodic
checkpoints stay valid. Exit status: 0 all runs done, 1 some run failed, 2 bad arguments/definitions,
130 interrupted.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import yaml

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
EXPERIMENTS_DIR = Path(__file__).resolve().parent / "experiments"
DEFAULT_RUNS_ROOT = ROOT / "runs" / "experiments"
DONE_NAME = "done.json"
WARMUP_CHECKPOINT_NAME = "checkpoint_warmup.pt"  # skill_critic_ros.core.runner.WARMUP_CHECKPOINT_NAME
DONE_FORMAT = "skill_critic_ros.experiment_run/1"
PIPELINE_IN_PROCESS = "in-process"
STOP_DEADLINE_S = 30.0  # SIGINT -> SIGKILL
ATTEMPTS_NAME = "attempts.jsonl"  # one line per attempt: start step, seconds, exit code, machine
CURRENT_ATTEMPT_NAME = "attempt_current.json"  # the running attempt, rewritten every HEARTBEAT_S
HEARTBEAT_S = 30.0  # a harness killed outright (SIGKILL, the machine gone) loses at most this much wall-clock
# Trainer parameters the harness owns: an experiment or budget must not set them.
HARNESS_KEYS = frozenset({"task", "algo", "seed", "run_dir", "resume", "skill_checkpoint", "dataset", "num_threads"})
ALGOS = ("skill_critic", "spirl", "reskill", "sac", "bc_sac")
FORK_ALGOS = ("skill_critic", "spirl", "reskill")  # skill_critic_ros.core.runner.FORK_ALGOS


class DefinitionError(ValueError):
    """An experiment or budget definition is malformed (names the file and the entry)."""


# ----------------------------------------------------------------------------------------------------
# Definitions
# ----------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Variant:
    """One configuration of an experiment: a task, an algorithm and trainer overrides."""

    name: str
    task: str
    algo: str
    overrides: dict = field(default_factory=dict, hash=False, compare=False)
    fork_from: str = ""  # another variant (same task, skill_critic) whose warm-up checkpoint this run starts at


@dataclass(frozen=True)
class Budget:
    name: str
    collect_demos: dict
    pretrain: dict
    trainer: dict
    stage1_name: str = ""  # the budget whose Stage 1 this one uses (``stage1: <budget>``); "" = its own

    @property
    def stage1_of(self) -> str:
        return self.stage1_name or self.name

    @property
    def total_steps(self) -> int:
        return int(self.trainer["total_steps"])


@dataclass(frozen=True)
class Experiment:
    name: str
    path: Path
    seeds: tuple[int, ...]
    variants: tuple[Variant, ...]
    budgets: dict

    def budget(self, name: str) -> Budget:
        if name not in self.budgets:
            raise DefinitionError(f"{self.path}: no budget {name!r} (have {sorted(self.budgets)})")
        b = self.budgets[name] or {}
        unknown = set(b) - {"collect_demos", "pretrain", "trainer", "stage1"}
        if unknown:
            raise DefinitionError(f"{self.path}: budget {name!r} has unknown sections {sorted(unknown)}")
        trainer = dict(b.get("trainer") or {})
        if "total_steps" not in trainer:
            raise DefinitionError(f"{self.path}: budget {name!r} must set trainer.total_steps")
        _check_harness_keys(trainer, f"{self.path}: budget {name!r}")
        ref = b.get("stage1")
        if ref is None:
            return Budget(name, dict(b.get("collect_demos") or {}), dict(b.get("pretrain") or {}), trainer)
        # ``stage1: <other budget>``: the same demonstrations and skills as that budget (one Stage 1 on disk)
        if "collect_demos" in b or "pretrain" in b:
            raise DefinitionError(f"{self.path}: budget {name!r} sets stage1: {ref!r}, so it cannot set "
                                  "collect_demos or pretrain too")
        if ref == name or ref not in self.budgets or "stage1" in (self.budgets[ref] or {}):
            raise DefinitionError(f"{self.path}: budget {name!r}: stage1 must name another budget with its own "
                                  f"Stage 1 (have {sorted(k for k in self.budgets if k != name)}), not {ref!r}")
        other = self.budget(ref)
        return Budget(name, other.collect_demos, other.pretrain, trainer, ref)


def _check_harness_keys(overrides: dict, where: str) -> None:
    bad = sorted(set(overrides) & HARNESS_KEYS)
    if bad:
        raise DefinitionError(f"{where}: {bad} are set by the harness, not by a definition")


def resolve_experiment_path(name_or_path: str) -> Path:
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return p.resolve()
    return EXPERIMENTS_DIR / f"{name_or_path}.yaml"


def load_experiment(name_or_path: str) -> Experiment:
    """Read ``benchmarks/experiments/<name>.yaml`` (or a path): variants, seeds and budgets."""
    path = resolve_experiment_path(name_or_path)
    if not path.is_file():
        have = sorted(p.stem for p in EXPERIMENTS_DIR.glob("*.yaml") if p.stem != "budgets")
        raise DefinitionError(f"no experiment {name_or_path!r} ({path} missing; have {have})")
    doc = yaml.safe_load(path.read_text()) or {}
    name = str(doc.get("name") or path.stem)
    seeds = tuple(int(s) for s in doc.get("seeds", [0]))
    variants: list[Variant] = []
    if "grid" in doc:
        g = doc["grid"]
        for task in g["tasks"]:
            for algo in g["algos"]:
                variants.append(Variant(str(algo), str(task), str(algo), dict(g.get("set") or {})))
    for i, v in enumerate(doc.get("variants") or []):
        where = f"{path}: variants[{i}]"
        missing = {"name", "task", "algo"} - set(v)
        if missing:
            raise DefinitionError(f"{where} lacks {sorted(missing)}")
        unknown = set(v) - {"name", "task", "algo", "set", "fork_from"}
        if unknown:
            raise DefinitionError(f"{where} has unknown keys {sorted(unknown)} (allowed: name, task, algo, set, fork_from)")
        variants.append(Variant(str(v["name"]), str(v["task"]), str(v["algo"]), dict(v.get("set") or {}),
                                str(v.get("fork_from") or "")))
    if not variants:
        raise DefinitionError(f"{path}: no 'grid' and no 'variants'")
    seen = set()
    for v in variants:
        if v.algo not in ALGOS:
            raise DefinitionError(f"{path}: variant {v.name!r}: algo {v.algo!r} is not one of {ALGOS}")
        _check_harness_keys(v.overrides, f"{path}: variant {v.name!r}")
        if (v.task, v.name) in seen:
            raise DefinitionError(f"{path}: variant {v.name!r} appears twice for task {v.task!r}")
        seen.add((v.task, v.name))
    by_key = {(v.task, v.name): v for v in variants}
    for v in variants:
        if not v.fork_from:
            continue
        src = by_key.get((v.task, v.fork_from))
        where = f"{path}: variant {v.name!r}: fork_from {v.fork_from!r}"
        if src is None:
            raise DefinitionError(f"{where} must name a variant of task {v.task!r}")
        chain = [v.name]
        while src is not None and src.fork_from:  # a fork of a fork: the source extends its own source's warm-up
            if src.name in chain:
                raise DefinitionError(f"{where}: the forks form a cycle ({' -> '.join([*chain, src.name])})")
            chain.append(src.name)
            src = by_key.get((v.task, src.fork_from))
        src = by_key[(v.task, v.fork_from)]
        if v.algo not in FORK_ALGOS or src.algo != "skill_critic":
            raise DefinitionError(f"{where}: only {', '.join(FORK_ALGOS)} variants fork, from skill_critic variants")
        if src.overrides.get("warmup_checkpoint") is not True:
            raise DefinitionError(f"{where}: the source must set warmup_checkpoint: true (its fork point)")
    if "budgets" in doc:
        budgets = doc["budgets"]
    elif "budgets_file" in doc:
        budgets = yaml.safe_load((path.parent / doc["budgets_file"]).read_text())
    else:
        raise DefinitionError(f"{path}: needs 'budgets' or 'budgets_file'")
    return Experiment(name, path, seeds, tuple(variants), dict(budgets))


# ----------------------------------------------------------------------------------------------------
# Runs
# ----------------------------------------------------------------------------------------------------
def format_value(v: Any) -> str:
    """A parameter value as text that ``config.parse_value`` reads back as the same value."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return json.dumps(list(v))
    return str(v)


def set_args(values: dict) -> list[str]:
    out: list[str] = []
    for k, v in values.items():
        out += ["--set", f"{k}={format_value(v)}"]
    return out


def skill_weights_sha256(path: Path) -> str:
    """The digest of a skill checkpoint's model (``core.skills.skill_weights_sha256``; imports torch)."""
    from skill_critic_ros.core.skills import skill_weights_sha256 as digest

    return digest(path)


@dataclass
class Stage1:
    """The shared Stage 1 products of one budget: demonstrations and the skill checkpoint.

    ``pinned``: a skill checkpoint made earlier (``--stage1-skills``, e.g. one archived under
    ``benchmarks/results/``) to use instead of pretraining. Pretraining is bit-identical only on one CPU
    model, and ``runs/`` does not outlive a machine, so a pinned checkpoint is how the seeds of one Stage 1
    build are spread over sessions and machines. The demonstrations are collected as usual (deterministic:
    their content fingerprint is the same on every machine) and must be the ones the checkpoint was
    pretrained on; the checkpoint's pretraining settings must be the budget's.

    ``pinned_demos``: a demonstrations file collected earlier (``--stage1-demos``) to use instead of
    collecting, since the paper's 85,000 take ~21 min here. Its recorded collection settings must be the
    budget's, and it is linked (not copied: 2.4 GB at the paper's scale) as this root's ``demos.h5``."""

    root: Path
    budget: Budget
    python: str = sys.executable
    pinned: Path | None = None
    pinned_demos: Path | None = None

    @property
    def dir(self) -> Path:
        return self.root / "stage1" / self.budget.stage1_of

    @property
    def demos(self) -> Path:
        return self.dir / "demos.h5"

    @property
    def skills(self) -> Path:
        return self.dir / "pretrain" / "skills.pt"

    @property
    def done_path(self) -> Path:
        return self.dir / DONE_NAME

    def commands(self) -> list[list[str]]:
        """The commands that make Stage 1: collection, then pretraining unless a checkpoint is pinned."""
        collect = {**self.budget.collect_demos, "out": str(self.demos), "progress": False}
        pretrain = {**self.budget.pretrain, "dataset": str(self.demos), "output_dir": str(self.skills.parent),
                    "progress": False}
        cmds = [] if self.pinned_demos is not None else [[self.python, "-m", "sim_bridge.demos", *set_args(collect)]]
        if self.pinned is None:
            cmds.append([self.python, "-m", "skill_critic_ros.pretrain_main", *set_args(pretrain)])
        return cmds

    def is_done(self) -> bool:
        return self.done_path.is_file() and self.skills.is_file() and self.demos.is_file()

    def pinned_problems(self) -> list[str]:
        """Why the pinned checkpoint cannot be this budget's Stage 1 with the collected demonstrations."""
        from sim_bridge.dataset import load_dataset
        from skill_critic_ros.core.io import safe_torch_load

        meta = safe_torch_load(self.pinned).get("meta") or {}
        problems = []
        want, have = meta.get("dataset_fingerprint", ""), load_dataset(self.demos).fingerprint()
        if want != have:
            problems.append(f"it was pretrained on demonstrations with fingerprint {want or '(none recorded)'}, "
                            f"{self.demos} has {have}")
        used = meta.get("params") or {}
        for k, v in sorted(self.budget.pretrain.items()):
            if k not in used:
                problems.append(f"pretrain {k}: the budget says {v!r}, the checkpoint records no value")
            elif json.loads(json.dumps(used[k])) != json.loads(json.dumps(v)):  # tuples vs YAML lists
                problems.append(f"pretrain {k}: the budget says {v!r}, the checkpoint used {used[k]!r}")
        return problems

    def pinned_demos_problems(self) -> list[str]:
        """Why the pinned demonstrations are not what this budget's collection would write."""
        from sim_bridge import demos
        from sim_bridge.dataset import load_dataset

        p = demos.parse_args(set_args({**self.budget.collect_demos, "out": str(self.demos)}))
        want = json.loads(json.dumps(demos.dataset_meta(p)))  # tuples vs lists, as the file stores them
        data = load_dataset(self.pinned_demos)
        have = json.loads(json.dumps({k: data.meta.get(k) for k in want}))
        problems = [f"{k}: the budget's collection records {want[k]!r}, the file {have[k]!r}"
                    for k in sorted(want) if have[k] != want[k]]
        n = p["num_trajectories"]
        if data.num_episodes > n or (data.num_episodes != n and not p["drop_failed"]):
            problems.append(f"num_trajectories: the budget says {n}, the file holds {data.num_episodes} episodes")
        return problems

    def _link_pinned_demos(self) -> str | None:
        """Make this root's ``demos.h5`` the pinned file; the reason if other demonstrations are in its place."""
        from sim_bridge.dataset import load_dataset

        d, src = self.demos, self.pinned_demos
        if d.exists():  # a file or a link: kept if it is the pinned data
            if d.samefile(src) or load_dataset(d).fingerprint() == load_dataset(src).fingerprint():
                return None
            return f"{d} holds other demonstrations than the pinned {src}: use another --root"
        d.parent.mkdir(parents=True, exist_ok=True)
        tmp = d.with_name(d.name + ".link")
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(src)
        os.replace(tmp, d)  # atomic; also replaces a dangling link (that Stage 1 is then made again)
        return None

    def ensure(self, write: Callable[[str], None]) -> bool:
        """Make the Stage 1 products unless they exist; False if a command failed (see stage1.log)."""
        tag = f"[stage1 {self.budget.stage1_of}]"
        if self.is_done():
            if self.pinned_demos is not None:
                try:
                    problem = self._link_pinned_demos()
                except Exception as e:  # noqa: BLE001 -- an unreadable file: say which, run nothing
                    problem = f"cannot compare {self.demos} with the pinned {self.pinned_demos}: {e}"
                if problem:
                    write(f"{tag} FAILED: {problem}")
                    return False
            try:
                other = self.pinned is not None and skill_weights_sha256(self.skills) != skill_weights_sha256(self.pinned)
            except Exception as e:  # noqa: BLE001 -- an unreadable checkpoint: say which, run nothing
                write(f"{tag} FAILED: cannot compare {self.skills} with the pinned {self.pinned}: {e}")
                return False
            if other:
                write(f"{tag} FAILED: {self.skills} is another Stage 1 build than the pinned {self.pinned} "
                      f"(other weights); runs from two builds must not mix: use another --root")
                return False
            write(f"{tag} reusing {self.skills} (made {read_json(self.done_path)['finished']})")
            return True
        self.dir.mkdir(parents=True, exist_ok=True)
        log = self.dir / "stage1.log"
        t0 = time.time()
        steps = []
        linked = {}
        if self.pinned_demos is not None:
            try:
                problems = self.pinned_demos_problems()
                if not problems and (problem := self._link_pinned_demos()):
                    problems = [problem]
            except Exception as e:  # noqa: BLE001 -- e.g. not a demonstrations file
                problems = [f"unreadable ({type(e).__name__}: {e})"]
            if problems:
                write(f"{tag} FAILED: the pinned demonstrations {self.pinned_demos} do not fit: " + "; ".join(problems))
                return False
            linked = {"demos_from": str(self.pinned_demos)}
            write(f"{tag} demonstrations from the pinned {self.pinned_demos} (linked as {self.demos})")
        for cmd in self.commands():
            write(f"{tag} {' '.join(cmd[1:4])} ... (log {log})")
            t = time.time()
            with open(log, "a") as f:
                f.write(f"\n$ {' '.join(cmd)}\n")
                f.flush()
                rc = subprocess.call(cmd, cwd=ROOT, stdout=f, stderr=subprocess.STDOUT, env=child_env())
            steps.append({"command": cmd, "seconds": round(time.time() - t, 1), "rc": rc})
            if rc != 0:
                write(f"{tag} FAILED (exit {rc}); see {log}")
                return False
        restored = {}
        if self.pinned is not None:
            try:
                problems = self.pinned_problems()
            except Exception as e:  # noqa: BLE001 -- e.g. not a skill checkpoint
                problems = [f"unreadable ({type(e).__name__}: {e})"]
            if problems:
                write(f"{tag} FAILED: the pinned {self.pinned} does not fit: " + "; ".join(problems))
                return False
            self.skills.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.skills.with_name(self.skills.name + ".tmp")
            shutil.copyfile(self.pinned, tmp)
            os.replace(tmp, self.skills)  # atomic: a half-copied checkpoint is never skills.pt
            restored = {"restored_from": str(self.pinned), "skill_weights_sha256": skill_weights_sha256(self.skills)}
            write(f"{tag} skills from the pinned {self.pinned} (weights {restored['skill_weights_sha256'][:12]})")
        atomic_write_json(self.done_path, {"format": DONE_FORMAT, "finished": now_iso(),
                                           "seconds": round(time.time() - t0, 1), "steps": steps, **linked, **restored,
                                           "budget": {"collect_demos": self.budget.collect_demos,
                                                      "pretrain": self.budget.pretrain}})
        write(f"{tag} done in {time.time() - t0:.0f} s: {self.skills}")
        return True


@dataclass
class Run:
    """One Stage 2 run: a variant at a seed, with the budget's schedule."""

    experiment: str
    budget: Budget
    variant: Variant
    seed: int
    root: Path
    stage1: Stage1
    extra: dict = field(default_factory=dict)  # command-line --set overrides (all runs)
    python: str = sys.executable
    source: "Run | None" = None  # the run whose warm-up checkpoint this one forks from (variant.fork_from)
    to_fork_point: bool = False  # planned only as a source: run to its own warm-up checkpoint, no further

    @property
    def name(self) -> str:
        return f"{self.variant.task}/{self.variant.name}_s{self.seed}"

    @property
    def dir(self) -> Path:
        return self.root / self.experiment / self.budget.name / self.variant.task / f"{self.variant.name}_s{self.seed}"

    @property
    def total_steps(self) -> int:
        return int(self.trainer_values()["total_steps"])

    def trainer_values(self) -> dict:
        return {**self.budget.trainer, **self.variant.overrides, **self.extra}

    def invocation_values(self) -> dict:
        """The trainer values of this invocation: ``trainer_values`` with ``total_steps`` at ``stop_step``."""
        return {**self.trainer_values(), "total_steps": self.stop_step}

    @property
    def stop_step(self) -> int:
        """The env step this invocation trains to: the warm-up end for a source run to its fork point
        (never past the run's own total_steps)."""
        return min(self.warmup_steps, self.total_steps) if self.to_fork_point else self.total_steps

    @property
    def warmup_checkpoint(self) -> Path:
        """This run's own warm-up checkpoint (written if it sets ``warmup_checkpoint: true``)."""
        return self.dir / WARMUP_CHECKPOINT_NAME

    def reached(self) -> bool:
        """Nothing left to do in this invocation: done, or (a source run to its fork point) that point exists."""
        return self.done() is not None or (self.to_fork_point and self.warmup_checkpoint.is_file())

    def command(self) -> list[str]:
        task_file = ROOT / "params" / "tasks" / f"{self.variant.task}.yaml"
        files = ["--params-file", str(task_file)] if task_file.is_file() else []
        owned = {"task": self.variant.task, "algo": self.variant.algo, "seed": self.seed, "run_dir": str(self.dir),
                 "resume": True, "skill_checkpoint": str(self.stage1.skills), "dataset": str(self.stage1.demos),
                 "num_threads": 1}
        fork = ["--fork-from", str(self.fork_point)] if self.source is not None else []
        return [self.python, "-m", "skill_critic_ros.train_main", *files,
                *set_args(self.invocation_values()), *set_args(owned), *fork]

    @property
    def fork_point(self) -> Path:
        """The source's warm-up checkpoint (fork runs only)."""
        return self.source.warmup_checkpoint

    def done(self) -> dict | None:
        """The done marker if it is valid for this budget (same total_steps, checkpoint present)."""
        path = self.dir / DONE_NAME
        if not path.is_file() or not (self.dir / "checkpoint.pt").is_file():
            return None
        try:
            d = read_json(path)
        except (OSError, ValueError):
            return None
        return d if d.get("format") == DONE_FORMAT and int(d.get("total_steps", -1)) == self.total_steps else None

    def logged_step(self) -> int:
        """The newest env step in metrics.csv (0 if none): progress of a running or partial run."""
        return last_csv_step(self.dir / "metrics.csv")

    @property
    def warmup_steps(self) -> int:
        """This run's ``hl_warmup_steps``."""
        return int(self.trainer_values()["hl_warmup_steps"])

    @property
    def first_step(self) -> int:
        """The env step this run's own work starts at: its source's warm-up end for a fork, else 0."""
        return self.source.warmup_steps if self.source is not None else 0

    @property
    def fork_depth(self) -> int:
        """0 for a run from step 0, 1 for a fork of one, 2 for a fork of a fork (an extended warm-up's)."""
        return 0 if self.source is None else 1 + self.source.fork_depth

    def steps_to_run(self) -> int:
        """The env steps this run itself trains in this invocation (a fork: those after its fork point; a
        source run to its fork point: those up to it)."""
        return self.stop_step - self.first_step

    def steps_run(self, resuming: bool = False) -> int:
        """Of ``steps_to_run``, those done: logged in metrics.csv, or with ``resuming`` (a run about to be
        continued) those up to its checkpoint, where it resumes -- its newer rows are dropped then."""
        if self.reached():
            return self.steps_to_run()
        ckpt = self.dir / "checkpoint.pt"
        step = (checkpoint_steps(ckpt) if ckpt.is_file() else 0) if resuming else self.logged_step()
        return min(max(0, step - self.first_step), self.steps_to_run())


def last_csv_step(path: Path) -> int:
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            f.seek(max(0, f.tell() - 4096))
            lines = f.read().decode(errors="replace").strip().splitlines()
    except OSError:
        return 0
    for line in reversed(lines):
        head = line.split(",", 1)[0]
        try:
            return int(float(head))
        except ValueError:
            continue
    return 0


def checkpoint_steps(path: Path) -> int:
    """env_steps stored in a runner checkpoint (loaded with weights_only=True, memory-mapped: the harness
    asks this of every unfinished run, and their replay buffers are hundreds of MB)."""
    from skill_critic_ros.core.io import safe_torch_load

    return int(safe_torch_load(path, mmap=True)["env_steps"])


# ----------------------------------------------------------------------------------------------------
# Small utilities
# ----------------------------------------------------------------------------------------------------
def machine() -> str:
    """The CPU model (lscpu), core count and kernel of this machine: floating-point results, and so runs,
    are bit-identical only on the same CPU model (a Stage 1 rebuilt on another one differs)."""
    model = platform.processor() or "unknown CPU"
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
        m = re.search(r"^Model name:\s*(.+)$", out, re.M)
        model = m.group(1).strip() if m else model
    except (OSError, subprocess.SubprocessError):
        pass
    return f"{model}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


def now_iso(t: float | None = None) -> str:
    """Local time (now, or the epoch seconds ``t``) as the harness's files write it."""
    return time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(t))


def read_json(path: Path) -> dict:
    return json.loads(Path(path).read_text())


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=1)).encode())


def atomic_write_bytes(path: Path, data: bytes) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


# The run archive of a report folder (report.py --out OUT): what a report needs of each run, kept in git
ARCHIVE_DIR = "runs"  # OUT/runs/<task>/<variant>[_<pipeline>]_s<seed>/
STAGE1_NAME = "stage1.json"  # OUT/stage1.json: the Stage 1 the archived runs came from


def archive_run_dir(archive: Path, task: str, variant: str, seed: int, pipeline: str = PIPELINE_IN_PROCESS) -> Path:
    """A run's folder in the run archive ``archive`` (``OUT/runs``)."""
    pipe = "" if pipeline == PIPELINE_IN_PROCESS else "_" + pipeline.replace("-", "_")
    return Path(archive) / task / f"{variant}{pipe}_s{seed}"


def child_env() -> dict:
    env = dict(os.environ)
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def fmt_time(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    m, s = divmod(int(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h}h{m:02d}m{s:02d}s" if h else f"{m}m{s:02d}s"


# ----------------------------------------------------------------------------------------------------
# Execution
# ----------------------------------------------------------------------------------------------------
@dataclass
class Outcome:
    run: Run
    status: str  # done | skipped | failed | interrupted
    seconds: float = 0.0
    detail: str = ""


def clear_partial(run: Run) -> None:
    """A run without a checkpoint restarts from step 0: drop its partial metrics and TB events."""
    for p in [run.dir / "metrics.csv", *run.dir.glob("events.out.tfevents.*")]:
        p.unlink(missing_ok=True)


def share_niceness(pid: int) -> bool:
    """Give a run started in its own session this harness's niceness, in the scheduler's terms.

    On Linux with scheduler autogroups (CONFIG_SCHED_AUTOGROUP, on by default) a new session gets its own
    autogroup, and CPU time is shared between autogroups by the autogroup's nice value (0), not the
    processes': ``nice -n 19 experiments.py`` alone would leave every run competing at full weight with
    the rest of the machine (tests, CI, a second harness). True if the run's autogroup was set."""
    nice = os.getpriority(os.PRIO_PROCESS, 0)
    autogroup = Path(f"/proc/{pid}/autogroup")
    if nice <= 0 or not autogroup.is_file():
        return False
    try:
        autogroup.write_text(f"{nice}\n")
    except OSError:  # the process has ended, or this kernel refuses the change: the run goes on as it was
        return False
    return True


def stop_process(proc: subprocess.Popen, deadline_s: float = STOP_DEADLINE_S) -> None:
    """SIGINT to the child's process group (it checkpoints nothing new, exits 130), SIGKILL after a deadline."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=deadline_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    except ProcessLookupError:
        pass


def wait_for_fork_point(run: Run, stop: threading.Event, finished: dict) -> Outcome | None:
    """A fork run waits until its source has written the warm-up checkpoint; an Outcome if it never will."""
    while not run.fork_point.is_file():
        if stop.is_set():
            return Outcome(run, "interrupted")
        ended = finished.get(run.source.name)
        if ended is not None and ended.is_set() and not run.fork_point.is_file():
            return Outcome(run, "failed", detail=f"source {run.source.name} ended without {run.fork_point}")
        time.sleep(1.0)
    return None


def append_attempt(run_dir: Path, record: dict) -> None:
    with open(run_dir / ATTEMPTS_NAME, "a") as f:
        f.write(json.dumps(record) + "\n")
        f.flush()
        os.fsync(f.fileno())


def write_current_attempt(run_dir: Path, start_step: int, t0: float, pid: int, host: str) -> None:
    """The heartbeat of a running attempt: what ``recover_lost_attempt`` needs if this harness dies unseen."""
    atomic_write_json(run_dir / CURRENT_ATTEMPT_NAME, {
        "start": start_step, "started": t0, "updated": time.time(), "pid": pid, "machine": host})


def training_pid_alive(pid: int, run_dir: Path) -> bool:
    """True if ``pid`` is a live process whose command line names ``run_dir`` (not a reused pid)."""
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return False
    return f"run_dir={run_dir}" in cmdline


def recover_lost_attempt(run_dir: Path) -> int | None:
    """An attempt whose harness was killed outright left its heartbeat and no attempts.jsonl line: add that
    line (``rc`` null, ``lost``: true, its seconds to the last heartbeat) so done.json's wall-clock counts it.
    Returns the pid instead, touching nothing, if that attempt's training is still running."""
    current = run_dir / CURRENT_ATTEMPT_NAME
    if not current.is_file():
        return None
    try:
        beat = json.loads(current.read_text())
        if training_pid_alive(int(beat["pid"]), run_dir):
            return int(beat["pid"])
        record = {"start": int(beat["start"]), "seconds": round(float(beat["updated"]) - float(beat["started"]), 1),
                  "rc": None, "ended": now_iso(float(beat["updated"])),
                  "machine": beat.get("machine", ""), "lost": True}
    except (ValueError, KeyError, TypeError) as e:  # a torn or foreign file: say so, keep the run going
        print(f"[experiments] {current}: unreadable heartbeat ({type(e).__name__}: {e}); its attempt is not "
              f"counted", file=sys.stderr)
        current.unlink(missing_ok=True)
        return None
    append_attempt(run_dir, record)
    current.unlink()
    return None


def execute(run: Run, stop: threading.Event, running: dict, finished: dict | None = None) -> Outcome:
    """Run (or continue) one Stage 2 run in a subprocess; write done.json when it finished.

    ``finished``: run name -> threading.Event set when that run's execute returned (fork sources)."""
    if run.reached():
        return Outcome(run, "skipped")
    if stop.is_set():
        return Outcome(run, "interrupted")
    ckpt = run.dir / "checkpoint.pt"
    if run.to_fork_point and ckpt.is_file() and checkpoint_steps(ckpt) >= run.warmup_steps:
        return Outcome(run, "failed", detail=f"its checkpoint is past the warm-up end ({run.warmup_steps}) "
                                             f"but there is no {run.warmup_checkpoint}: the fork point is lost")
    if run.source is not None and not ckpt.is_file():
        waited = wait_for_fork_point(run, stop, finished or {})
        if waited is not None:
            return waited
    run.dir.mkdir(parents=True, exist_ok=True)
    alive = recover_lost_attempt(run.dir)
    if alive is not None:
        return Outcome(run, "failed", detail=f"its previous attempt is still training as pid {alive} (its harness "
                                             f"was killed?); stop that process first")
    start_step = checkpoint_steps(ckpt) if ckpt.is_file() else 0
    if start_step == 0:
        clear_partial(run)
    cmd = run.command()
    host = machine()
    atomic_write_json(run.dir / "run_info.json", {
        "experiment": run.experiment, "budget": run.budget.name, "task": run.variant.task,
        "variant": run.variant.name, "algo": run.variant.algo, "seed": run.seed, "pipeline": PIPELINE_IN_PROCESS,
        "overrides": run.invocation_values(), "stage1": str(run.stage1.skills), "command": cmd, "machine": host,
        **({"fork_from": str(run.fork_point)} if run.source is not None else {})})
    t0 = time.time()
    with open(run.dir / "train.log", "a") as log:
        log.write(f"\n=== attempt {now_iso()} from step {start_step}\n$ {' '.join(cmd)}\n")
        log.flush()
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, env=child_env(),
                                start_new_session=True)
        share_niceness(proc.pid)
        running[run.name] = proc
        beat = 0.0
        try:
            while True:
                if time.time() - beat >= HEARTBEAT_S:
                    beat = time.time()
                    write_current_attempt(run.dir, start_step, t0, proc.pid, host)
                try:
                    rc = proc.wait(timeout=1.0)
                    break
                except subprocess.TimeoutExpired:
                    if stop.is_set():
                        stop_process(proc)
                        rc = proc.returncode
                        break
        finally:
            running.pop(run.name, None)
    seconds = time.time() - t0
    append_attempt(run.dir, {"start": start_step, "seconds": round(seconds, 1), "rc": rc, "ended": now_iso(),
                             "machine": host})
    (run.dir / CURRENT_ATTEMPT_NAME).unlink(missing_ok=True)
    if rc != 0:
        status = "interrupted" if stop.is_set() else "failed"
        return Outcome(run, status, seconds, f"exit {rc}; see {run.dir / 'train.log'}")
    steps = checkpoint_steps(ckpt) if ckpt.is_file() else -1
    if steps < run.stop_step:
        return Outcome(run, "failed", seconds, f"exit 0 but checkpoint at step {steps} < {run.stop_step}")
    if run.to_fork_point:  # unfinished by design: no done.json, so asking for it later continues it
        if not run.warmup_checkpoint.is_file():
            return Outcome(run, "failed", seconds, f"exit 0 but no {run.warmup_checkpoint}")
        return Outcome(run, "done", seconds, "to its fork point")
    attempts = [json.loads(line) for line in (run.dir / ATTEMPTS_NAME).read_text().splitlines() if line.strip()]
    atomic_write_json(run.dir / DONE_NAME, {
        "format": DONE_FORMAT, "total_steps": run.total_steps, "env_steps": steps, "finished": now_iso(),
        "wall_seconds": round(sum(a["seconds"] for a in attempts), 1), "attempts": len(attempts)})
    return Outcome(run, "done", seconds)


def execute_safely(run: Run, stop: threading.Event, running: dict, finished: dict | None = None) -> Outcome:
    """``execute`` with any harness-side error (e.g. an unreadable checkpoint) turned into a failed run."""
    try:
        return execute(run, stop, running, finished)
    except Exception as e:  # noqa: BLE001 -- one broken run must not stop the others
        return Outcome(run, "failed", detail=f"{type(e).__name__}: {e}")
    finally:
        if finished is not None and run.name in finished:
            finished[run.name].set()


def plan_runs(exp: Experiment, budget: Budget, root: Path, seeds: Sequence[int] | None = None,
              tasks: Sequence[str] | None = None, variants: Sequence[str] | None = None,
              extra: dict | None = None, python: str = sys.executable,
              stage1_skills: Path | None = None, stage1_demos: Path | None = None) -> tuple[Stage1, list[Run]]:
    stage1 = Stage1(root, budget, python, pinned=stage1_skills, pinned_demos=stage1_demos)
    chosen = [v for v in exp.variants if (not tasks or v.task in tasks) and (not variants or v.name in variants)]
    if not chosen:
        raise DefinitionError(f"no variant of {exp.name} matches tasks={tasks} variants={variants}")
    runs = [Run(exp.name, budget, v, s, root, stage1, dict(extra or {}), python)
            for s in (seeds or exp.seeds) for v in chosen]  # seed-major: every variant gets seed 0 first
    by_key = {(r.variant.task, r.variant.name, r.seed): r for r in runs}
    pending = list(runs)
    while pending:
        r = pending.pop()
        if r.variant.fork_from and r.source is None:
            src = by_key.get((r.variant.task, r.variant.fork_from, r.seed))
            if src is None:  # the source was filtered out: plan it too, to its fork point only
                v = next(v for v in exp.variants if (v.task, v.name) == (r.variant.task, r.variant.fork_from))
                src = by_key[(v.task, v.name, r.seed)] = Run(exp.name, budget, v, r.seed, root, stage1,
                                                              dict(extra or {}), python, to_fork_point=True)
                pending.append(src)
            r.source = src
    planned = list(by_key.values())
    for r in planned:  # a source that is a fork itself writes a warm-up checkpoint only if it extends the warm-up
        src = r.source
        if src is not None and src.source is not None and not src.first_step < src.warmup_steps:
            raise DefinitionError(
                f"{r.name} forks from {src.name}, a fork at step {src.first_step} whose own warm-up ends there "
                f"too (hl_warmup_steps {src.warmup_steps}): it never writes a warm-up checkpoint; a fork may "
                f"be a source only if it extends its source's warm-up")
    # sources before forks (and a fork's forks after it), so the workers start on the runs the forks wait for
    return stage1, sorted(planned, key=lambda r: r.fork_depth)


class RunArchive:
    """The run archive of a report folder (``report.py --out OUT``: ``OUT/runs/<task>/<variant>_s<seed>/``),
    written by the harness as its runs go (``run --archive OUT``).

    ``runs/`` does not outlive the machine: a run finished, or 1.6M steps into 2M, whose report was not
    yet made is lost with it. The report reads its archive for every run it does not find in ``runs/``, so
    a copy of each run's ``metrics.csv``, ``run_info.json`` and ``done.json`` there (the files the report
    writes itself; the final rollout, which needs the checkpoint, is left to the report) keeps its curves
    and tables. Each file is written atomically, ``metrics.csv`` up to its last whole line; an archived copy
    with more env steps, or finished where the live run is not, is never replaced by a shorter one (a
    rerun from step 0 on a new machine). Sources run only to their fork point are not archived."""

    def __init__(self, out: Path):
        self.out = Path(out)
        self.runs_dir = self.out / ARCHIVE_DIR
        self._copied: dict[Path, tuple[int, bool]] = {}  # run dir -> (env step, done) of its last copy

    def check_stage1(self, skills: Path) -> str | None:
        """An error if the archive records another Stage 1 model than ``skills``; else None, recording it
        (``OUT/stage1.json``) when the archive records none."""
        path = self.out / STAGE1_NAME
        digest = skill_weights_sha256(skills)
        was = read_json(path) if path.is_file() else {}
        if was.get("skill_weights_sha256") not in (None, digest):
            return (f"--archive {self.out}: its runs come from another Stage 1 model (skill_weights_sha256 "
                    f"{was['skill_weights_sha256'][:12]}... there, {digest[:12]}... here); archive elsewhere")
        if "skill_weights_sha256" not in was:
            atomic_write_json(path, {**was, "skill_checkpoint": os.path.relpath(skills, ROOT),
                                     "skill_weights_sha256": digest})
        return None

    def path(self, run: Run) -> Path:
        return archive_run_dir(self.runs_dir, run.variant.task, run.variant.name, run.seed)

    def update(self, runs: Sequence[Run]) -> None:
        for r in runs:
            if not r.to_fork_point:
                self.copy(r)

    def copy(self, run: Run) -> bool:
        """Copy ``run``'s files if it logged something new since the last copy; True if it did."""
        done, step = run.done(), run.logged_step()  # logged_step: 0 without metrics.csv
        if step == 0 or self._copied.get(run.dir) == (step, done is not None):
            return False
        dest = self.path(run)
        if (dest / "metrics.csv").is_file():
            kept_done = (dest / DONE_NAME).is_file()
            kept_step = last_csv_step(dest / "metrics.csv")
            if (kept_done and done is None) or kept_step > step:
                return False  # the archive holds more of this run than runs/ does
        data = (run.dir / "metrics.csv").read_bytes()
        atomic_write_bytes(dest / "metrics.csv", data[: data.rfind(b"\n") + 1])  # the trainer may be mid-line
        if (run.dir / "run_info.json").is_file():
            atomic_write_bytes(dest / "run_info.json", (run.dir / "run_info.json").read_bytes())
        if done is not None:
            atomic_write_json(dest / DONE_NAME, done)
        self._copied[run.dir] = (step, done is not None)
        return True


def run_experiment(stage1: Stage1, runs: list[Run], workers: int, progress_interval_s: float = 30.0,
                   write: Callable[[str], None] = print, archive: RunArchive | None = None) -> list[Outcome]:
    """Stage 1 (once), then every run in a pool of ``workers``; a progress line every interval, and with
    ``archive`` a copy of every run's metrics into a report's run archive at each line and at the end.

    SIGINT (Ctrl-C) and SIGTERM set a stop flag: the workers stop their children (SIGINT to the child's
    process group, SIGKILL after a deadline) and start no new run. Installing a handler (rather than
    inheriting an ignored SIGINT, as background jobs do) also gives every child the default SIGINT
    disposition, so the train CLI sees KeyboardInterrupt.
    """
    stop = threading.Event()
    previous = {}
    if threading.current_thread() is threading.main_thread():  # signal handlers only work there
        previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _run_all(stage1, runs, workers, progress_interval_s, write, stop, archive)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _run_all(stage1: Stage1, runs: list[Run], workers: int, progress_interval_s: float,
             write: Callable[[str], None], stop: threading.Event,
             archive: RunArchive | None = None) -> list[Outcome]:
    if not stage1.ensure(write):
        status = "interrupted" if stop.is_set() else "failed"
        return [Outcome(r, status, detail="stage 1 did not finish") for r in runs]
    if stop.is_set():
        return [Outcome(r, "interrupted") for r in runs]
    if archive is not None:
        if (error := archive.check_stage1(stage1.skills)) is not None:
            write(error)
            return [Outcome(r, "failed", detail="not started: " + error) for r in runs]
        archive.update(runs)  # runs finished earlier, not archived yet
    running: dict[str, subprocess.Popen] = {}
    total_steps = sum(r.steps_to_run() for r in runs)
    start_steps = sum(r.steps_run(resuming=True) for r in runs)
    todo = [r for r in runs if not r.reached()]
    write(f"[{runs[0].experiment} {runs[0].budget.name}] {len(runs)} runs, {len(runs) - len(todo)} already done, "
          f"{len(todo)} to run on {workers} workers; {total_steps} env steps in all")
    t0 = time.time()
    pool = ThreadPoolExecutor(max_workers=max(1, workers))
    finished = {r.source.name: threading.Event() for r in runs if r.source is not None}
    futures = [pool.submit(execute_safely, r, stop, running, finished) for r in runs]
    announced = False
    try:
        last = 0.0
        while not all(f.done() for f in futures):
            time.sleep(0.5)
            if stop.is_set() and not announced:
                announced = True
                write("interrupted: stopping the running trainings (their last checkpoints stay valid)")
            if time.time() - last >= progress_interval_s:
                last = time.time()
                write(progress_line(runs, futures, running, start_steps, total_steps, t0))
                if archive is not None:
                    archive.update(runs)
    finally:
        if not all(f.done() for f in futures):  # an exception in this loop: stop the children too
            stop.set()
        pool.shutdown(wait=True)
        if archive is not None:
            archive.update(runs)  # also what an interrupted run had logged
    outcomes = [f.result() for f in futures]
    write(progress_line(runs, futures, running, start_steps, total_steps, t0))
    return outcomes


def progress_line(runs, futures, running, start_steps: int, total_steps: int, t0: float) -> str:
    finished = [f.result() for f in futures if f.done()]
    done = sum(r.reached() for r in runs)
    failed = sum(o.status == "failed" for o in finished)
    steps = sum(r.steps_run() for r in runs)
    elapsed = time.time() - t0
    rate = (steps - start_steps) / elapsed if elapsed >= 1.0 else 0.0  # no rate from a first instant
    eta = (total_steps - steps) / rate if rate > 0 else math.inf
    return (f"[{runs[0].experiment} {runs[0].budget.name}] runs done {done}/{len(runs)} ({len(running)} running, "
            f"{failed} failed) | env steps {steps}/{total_steps} ({100.0 * steps / max(total_steps, 1):.1f}%) | "
            f"{rate:.0f} env steps/s | elapsed {fmt_time(elapsed)} | ETA {fmt_time(eta)}")


def status_table(runs: list[Run]) -> str:
    w = max([36, *(len(r.name) for r in runs)])  # the run column as wide as its longest name
    lines = [f"{'run':<{w}} {'state':<9} {'env steps':>17} {'wall':>9}"]
    for r in runs:
        d = r.done()
        if d:
            state, steps, wall = "done", d["env_steps"], fmt_time(d["wall_seconds"])
        else:
            state = "partial" if (r.dir / "checkpoint.pt").is_file() else ("started" if r.dir.exists() else "todo")
            if r.reached():  # not done, yet nothing to do: a source asked for only as one, at its fork point
                state = "forkpoint"
            steps, wall = r.logged_step(), "-"
        lines.append(f"{r.name:<{w}} {state:<9} {f'{steps}/{r.stop_step}':>17} {wall:>9}")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------------
# CLI
# ----------------------------------------------------------------------------------------------------
def parse_set(items: Sequence[str]) -> dict:
    from skill_critic_ros.config import parse_value

    out = {}
    for item in items:
        if "=" not in item:
            raise DefinitionError(f"--set {item!r}: expected name=value")
        k, v = item.split("=", 1)
        out[k.strip()] = parse_value(v)
    _check_harness_keys(out, "--set")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="benchmarks/experiments.py", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("run", "status", "commands"):
        p = sub.add_parser(name, help={"run": "run (or continue) an experiment",
                                       "status": "show the state of every run",
                                       "commands": "print the exact commands without running them"}[name])
        p.add_argument("experiment", help="main | ablations | path to an experiment YAML")
        p.add_argument("--budget", default="pilot", help="a budget of the experiment's budgets (default pilot)")
        p.add_argument("--seeds", type=int, nargs="+", help="seeds (default: the experiment's)")
        p.add_argument("--tasks", nargs="+", help="only these tasks")
        p.add_argument("--variants", nargs="+",
                       help="only these variants (for main: algorithm names); the source of a fork named here, "
                            "if not named itself, runs to its fork point only")
        p.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                       help="extra trainer override for every run (e.g. for smoke tests)")
        p.add_argument("--root", default=str(DEFAULT_RUNS_ROOT), help="runs root (default runs/experiments)")
        p.add_argument("--stage1-skills", metavar="SKILLS_PT",
                       help="use this skill checkpoint (e.g. an archived Stage 1 build) instead of pretraining; "
                            "the demonstrations are still collected (or pinned) and must be the ones it was "
                            "pretrained on")
        p.add_argument("--stage1-demos", metavar="DEMOS_H5",
                       help="use this demonstrations file instead of collecting (it is linked, not copied); its "
                            "recorded collection settings must be the budget's")
        if name == "run":
            p.add_argument("--workers", type=int, default=2, help="runs at once, one core each (default 2)")
            p.add_argument("--progress-interval", type=float, default=30.0, help="s between progress lines")
            p.add_argument("--archive", metavar="OUT",
                           help="copy every run's metrics.csv, run_info.json and done.json into the run archive "
                                "of this report folder (report.py --out OUT) at each progress line, so that they "
                                "outlive runs/")
    args = ap.parse_args(argv)
    try:
        exp = load_experiment(args.experiment)
        budget = exp.budget(args.budget)
        pinned = Path(args.stage1_skills).resolve() if args.stage1_skills else None
        if pinned is not None and not pinned.is_file():
            raise DefinitionError(f"--stage1-skills {args.stage1_skills}: no such file")
        pinned_demos = Path(args.stage1_demos).resolve() if args.stage1_demos else None
        if pinned_demos is not None and not pinned_demos.is_file():
            raise DefinitionError(f"--stage1-demos {args.stage1_demos}: no such file")
        stage1, runs = plan_runs(exp, budget, Path(args.root).resolve(), args.seeds, args.tasks, args.variants,
                                 parse_set(args.sets), stage1_skills=pinned, stage1_demos=pinned_demos)
    except (DefinitionError, OSError, yaml.YAMLError, KeyError) as e:
        print(f"experiments: {e}", file=sys.stderr)
        return 2
    if args.cmd == "status":
        print(f"stage 1 ({budget.stage1_of}): {'done' if stage1.is_done() else 'not made'} -> {stage1.skills}")
        print(status_table(runs))
        return 0
    if args.cmd == "commands":
        for cmd in stage1.commands():
            print(" ".join(cmd))
        if stage1.pinned_demos is not None:
            print(f"# demonstrations: {stage1.pinned_demos} linked as {stage1.demos} (its collection settings checked)")
        if stage1.pinned is not None:
            print(f"# skills: {stage1.pinned} copied to {stage1.skills} (its dataset fingerprint and settings checked)")
        for r in runs:
            print(" ".join(r.command()))
        return 0
    archive = RunArchive(Path(args.archive).resolve()) if args.archive else None
    outcomes = run_experiment(stage1, runs, args.workers, args.progress_interval, archive=archive)
    for o in outcomes:
        if o.status in ("failed", "interrupted"):
            print(f"  {o.status}: {o.run.name} {o.detail}")
    print(status_table(runs))
    if any(o.status == "interrupted" for o in outcomes):
        return 130
    return 1 if any(o.status == "failed" for o in outcomes) else 0


if __name__ == "__main__":
    sys.exit(main())
