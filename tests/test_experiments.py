"""The experiment harness (benchmarks/experiments.py) and its report (benchmarks/report.py) end to end.

One tiny experiment (two algorithms, one seed, 300 env steps, tiny networks, 100-step episodes, a
6-trajectory Stage 1) through the real commands: Stage 1 once, the train CLI as subprocesses, skip on
re-invocation, continuation of an unfinished run from its checkpoint, and the report's PNGs and table.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks import experiments, report  # noqa: E402
from benchmarks.experiments import atomic_write_json  # noqa: E402
from sim_bridge.dataset import load_dataset  # noqa: E402
from skill_critic_ros.core.io import atomic_torch_save, safe_torch_load  # noqa: E402

pytestmark = pytest.mark.timeout(240)

TINY = {
    "name": "tiny",
    "seeds": [0],
    "variants": [{"name": "skill_critic", "task": "diagonal_maze", "algo": "skill_critic"},
                 {"name": "sac", "task": "diagonal_maze", "algo": "sac"}],
    "budgets": {"tiny": {
        "collect_demos": {"num_trajectories": 6, "workers": 1, "seed": 0, "max_steps": 300},
        "pretrain": {"epochs": 1, "steps_per_epoch": 5, "batch_size": 16, "val_windows": 32, "encoder_units": 8,
                     "decoder_layers": 1, "decoder_units": 16, "prior_layers": 1, "prior_units": 16},
        "trainer": {"total_steps": 300, "max_episode_steps": 100, "hl_warmup_steps": 100, "learning_starts": 50,
                    "batch_size_hl": 16, "batch_size_ll": 16, "replay_size_hl": 1000, "replay_size_ll": 1000,
                    "critic_hidden": [16, 16], "actor_hidden": [16, 16], "eval_interval": 150,
                    "eval_episodes": 1, "checkpoint_interval": 100, "log_interval": 50, "tensorboard": False,
                    "progress_interval_s": 0.0},
    }},
}


def attempts(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "attempts.jsonl").read_text().splitlines()]


def last_step(run_dir: Path) -> int:
    return experiments.last_csv_step(run_dir / "metrics.csv")


def metric_rows(run_dir: Path, after: int = -1) -> list[dict]:
    """The rows of a run's metrics.csv after step ``after``: every filled value but the clock's and the rates"""
    import csv

    with open(run_dir / "metrics.csv") as fh:
        return [{k: v for k, v in r.items() if v != "" and not k.startswith(("wall", "rate/"))}
                for r in csv.DictReader(fh) if int(float(r["step"])) > after]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny experiment, run once at total_steps=200 and then continued to the budget's 300."""
    tmp = tmp_path_factory.mktemp("experiments")
    exp_file = tmp / "tiny.yaml"
    exp_file.write_text(yaml.safe_dump(TINY))
    root = tmp / "runs"
    base = ["--budget", "tiny", "--root", str(root)]
    # an unfinished run: trained (and checkpointed) to step 200 of a 300-step budget
    rc_partial = experiments.main(["run", str(exp_file), *base, "--workers", "2", "--progress-interval", "1",
                                   "--set", "total_steps=200"])
    runs = {name: root / "tiny" / "tiny" / "diagonal_maze" / f"{name}_s0" for name in ("skill_critic", "sac")}
    partial = {n: (last_step(d), experiments.checkpoint_steps(d / "checkpoint.pt")) for n, d in runs.items()}
    # the budget's run: must continue from the checkpoints
    rc_full = experiments.main(["run", str(exp_file), *base, "--workers", "2", "--progress-interval", "1"])
    return {"tmp": tmp, "exp": exp_file, "root": root, "base": base, "runs": runs, "rc": (rc_partial, rc_full),
            "partial": partial}


def test_runs_finish_with_done_markers_from_one_stage1(tiny):
    assert tiny["rc"] == (0, 0)
    stage1 = tiny["root"] / "stage1" / "tiny"
    assert (stage1 / "pretrain" / "skills.pt").is_file() and (stage1 / "demos.h5").is_file()
    assert stage1.joinpath("stage1.log").read_text().count("$ ") == 2  # collected and pretrained once
    for name, d in tiny["runs"].items():
        done = json.loads((d / "done.json").read_text())
        assert done["total_steps"] == 300 and done["env_steps"] == 300
        assert experiments.checkpoint_steps(d / "checkpoint.pt") == 300
        info = json.loads((d / "run_info.json").read_text())
        assert info["algo"] == name and info["pipeline"] == "in-process"
        assert f"skill_checkpoint={stage1 / 'pretrain' / 'skills.pt'}" in info["command"]
        assert "num_threads=1" in info["command"]
        # the machine: runs are bit-identical only on one CPU model, so every run and attempt names its own
        assert info["machine"] == experiments.machine() and info["machine"].split(",")[0].strip()
        assert all(a["machine"] == info["machine"] for a in attempts(d))


def test_the_report_names_the_machine_of_every_run():
    def run(host: str) -> report.RunData:
        return report.RunData(Path("x"), "diagonal_maze", "sac", "sac", 0, "in-process", machine=host)

    here = experiments.machine()
    # runs made before the machine was recorded: not attributed to the machine the report happens to run on
    line = report.machines_line([run(""), run("")])
    assert line.startswith("Machine: not recorded (2 runs, made before run_info.json named the machine; "
                           f"this report ran on {here})")
    line = report.machines_line([run("CPU A, 2 cores"), run("CPU B, 2 cores"), run("CPU B, 2 cores"), run("")])
    assert line.startswith("Machines: CPU A, 2 cores (1 run); CPU B, 2 cores (2 runs); not recorded (1 run")
    assert here in line
    assert report.machines_line([run("CPU A, 2 cores")]) == "Machine: CPU A, 2 cores (1 run). All shared with other work."


def test_unfinished_run_continues_from_its_checkpoint(tiny):
    for name, d in tiny["runs"].items():
        assert tiny["partial"][name] == (200, 200)
        a = attempts(d)
        assert [x["start"] for x in a] == [0, 200] and all(x["rc"] == 0 for x in a)
        log = (d / "train.log").read_text()
        assert "resuming at step 200" in log
        assert last_step(d) == 300
        steps = [int(float(line.split(",")[0])) for line in (d / "metrics.csv").read_text().splitlines()[1:]]
        assert steps == sorted(steps)  # no step logged twice out of order after the resume


def test_second_invocation_skips_finished_runs(tiny):
    before = {n: (d / "done.json").read_text() for n, d in tiny["runs"].items()}
    rc = experiments.main(["run", str(tiny["exp"]), *tiny["base"], "--workers", "2"])
    assert rc == 0
    for name, d in tiny["runs"].items():
        assert len(attempts(d)) == 2  # no new attempt
        assert (d / "done.json").read_text() == before[name]


def test_run_without_done_marker_is_rerun_and_without_checkpoint_restarts_clean(tiny):
    d = tiny["runs"]["sac"]
    (d / "done.json").unlink()
    (d / "checkpoint.pt").unlink()  # e.g. killed before its first checkpoint: partial metrics must go
    rc = experiments.main(["run", str(tiny["exp"]), *tiny["base"], "--variants", "sac", "--workers", "1"])
    assert rc == 0
    assert attempts(d)[-1]["start"] == 0 and (d / "done.json").is_file()
    steps = [int(float(line.split(",")[0])) for line in (d / "metrics.csv").read_text().splitlines()[1:]]
    assert steps == sorted(steps) and steps[-1] == 300


def test_an_attempt_whose_harness_was_killed_outright_still_counts_in_the_wall_clock(tiny, tmp_path):
    """SIGKILL (or the machine gone) gives the harness no chance to write the attempt's line: the heartbeat
    it left becomes that line at the next invocation, and a training still alive is not started twice."""
    root = tmp_path / "runs"
    shutil.copytree(tiny["root"] / "stage1", root / "stage1")  # the same Stage 1, products and all
    d = root / "tiny" / "tiny" / "diagonal_maze" / "sac_s0"
    args = ["run", str(tiny["exp"]), "--budget", "tiny", "--root", str(root), "--variants", "sac", "--workers", "1"]
    harness = subprocess.Popen([sys.executable, "-m", "benchmarks.experiments", *args, "--set", "total_steps=1000000"],
                               cwd=ROOT, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               env={**os.environ, "PYTHONPATH": str(ROOT)})
    beat_file = d / experiments.CURRENT_ATTEMPT_NAME
    try:
        deadline = time.monotonic() + 120.0
        while not beat_file.is_file():
            assert harness.poll() is None and time.monotonic() < deadline, "no heartbeat from the running attempt"
            time.sleep(0.05)
        beat = json.loads(beat_file.read_text())
        assert beat["start"] == 0 and beat["machine"] == experiments.machine()
        assert experiments.training_pid_alive(beat["pid"], d)
        os.killpg(harness.pid, signal.SIGKILL)  # the harness dies unseen; its training (own session) runs on
        harness.wait(timeout=30)
        # the training is alive: the run is not started a second time beside it, and nothing is recorded
        assert experiments.recover_lost_attempt(d) == beat["pid"]
        assert beat_file.is_file() and not (d / experiments.ATTEMPTS_NAME).exists()
    finally:
        for pid in {harness.pid, *([beat["pid"]] if beat_file.is_file() else [])}:
            try:
                os.killpg(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        harness.wait(timeout=30)
    deadline = time.monotonic() + 30.0
    while experiments.training_pid_alive(beat["pid"], d):
        assert time.monotonic() < deadline
        time.sleep(0.05)
    # the next invocation records the lost attempt first, then runs the budget's 300 steps
    assert experiments.main(args) == 0
    a = attempts(d)
    assert a[0]["rc"] is None and a[0]["lost"] is True and a[0]["start"] == 0 and a[0]["seconds"] >= 0
    assert a[1]["rc"] == 0 and "lost" not in a[1] and not beat_file.exists()
    done = json.loads((d / "done.json").read_text())
    assert done["attempts"] == 2 and done["wall_seconds"] == pytest.approx(sum(x["seconds"] for x in a), abs=0.11)
    # a torn heartbeat is reported and dropped, never a crash
    beat_file.write_text("{")
    assert experiments.recover_lost_attempt(d) is None and not beat_file.exists() and len(attempts(d)) == 2


def test_a_niced_harness_gives_its_runs_its_niceness():
    # A run starts in its own session, hence (Linux, sched autogroups) in its own autogroup, whose nice value
    # decides its CPU share: without share_niceness a harness under `nice -n 19` runs its trainings at nice 0
    if not Path("/proc/self/autogroup").is_file():
        pytest.skip("this kernel has no scheduler autogroups (CONFIG_SCHED_AUTOGROUP): nothing to share")
    child = (
        "import os, subprocess, sys\n"
        "from benchmarks import experiments\n"
        "os.nice(int(sys.argv[1]))\n"
        "p = subprocess.Popen(['sleep', '30'], start_new_session=True)\n"
        "try:\n"
        "    before = open(f'/proc/{p.pid}/autogroup').read().split()[-1]\n"
        "    shared = experiments.share_niceness(p.pid)\n"
        "    print(before, shared, open(f'/proc/{p.pid}/autogroup').read().split()[-1])\n"
        "finally:\n"
        "    p.kill(); p.wait()\n")

    def run(nice: int) -> list[str]:
        out = subprocess.run([sys.executable, "-c", child, str(nice)], cwd=ROOT, capture_output=True, text=True,
                             timeout=60, env={**os.environ, "PYTHONPATH": str(ROOT)})
        assert out.returncode == 0, out.stderr
        return out.stdout.split()

    base = os.getpriority(os.PRIO_PROCESS, 0)  # this test's own niceness (0 unless pytest itself runs niced)
    # a new session starts at autogroup nice 0; the harness's niceness is given to it
    assert run(7) == ["0", "True", str(min(base + 7, 19))]
    # a harness at nice 0 leaves its runs as they are
    assert run(0) == ["0", str(base > 0), str(base)]


def test_definitions_are_checked(tmp_path):
    bad = dict(TINY, variants=[{"name": "x", "task": "diagonal_maze", "algo": "skill_critic", "set": {"seed": 3}}])
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(bad))
    with pytest.raises(experiments.DefinitionError, match="set by the harness"):
        experiments.load_experiment(str(f))
    assert experiments.main(["status", str(f), "--budget", "tiny"]) == 2
    for name in ("main", "ablations"):  # the shipped definitions load and cover what the paper ran
        exp = experiments.load_experiment(name)
        assert len(exp.seeds) >= 3
        for b in ("pilot", "full"):
            exp.budget(b)
    main = experiments.load_experiment("main")
    assert {(v.task, v.algo) for v in main.variants} == {
        (t, a) for t in ("diagonal_maze", "curvy_tunnel") for a in experiments.ALGOS}
    # a budget that reuses another's Stage 1: the same products on disk, its own Stage 2 schedule
    medium, long = main.budget("medium"), main.budget("long")
    assert (long.stage1_of, long.collect_demos, long.pretrain) == ("medium", medium.collect_demos, medium.pretrain)
    assert long.total_steps > medium.total_steps
    s_medium, _ = experiments.plan_runs(main, medium, tmp_path)
    s_long, runs = experiments.plan_runs(main, long, tmp_path)
    assert s_long.skills == s_medium.skills and s_long.demos == s_medium.demos
    assert all(f"skill_checkpoint={s_medium.skills}" in r.command() for r in runs)
    assert all(r.dir.parts[-3] == "long" for r in runs)  # its runs live under their own budget
    for budgets, match in (({"a": {"stage1": "a", "trainer": {"total_steps": 1}}}, "another budget"),
                           ({"a": {"stage1": "nope", "trainer": {"total_steps": 1}}}, "another budget"),
                           ({"b": {"trainer": {"total_steps": 1}},
                             "a": {"stage1": "b", "pretrain": {"epochs": 1}, "trainer": {"total_steps": 1}}},
                            "cannot set")):
        f.write_text(yaml.safe_dump(dict(TINY, budgets=budgets)))
        with pytest.raises(experiments.DefinitionError, match=match):
            experiments.load_experiment(str(f)).budget("a")


def test_moving_share_counts_the_last_window():
    v = np.array([0.0, 1.0, 1.0, 0.0, 0.0, 1.0])
    assert report.moving_share(v, 2).tolist() == pytest.approx([0.0, 0.5, 1.0, 0.5, 0.0, 0.5])
    assert report.moving_share(v, 10).tolist() == pytest.approx([0, 1 / 2, 2 / 3, 2 / 4, 2 / 5, 3 / 6])


def test_the_last_tenth_of_a_run_averages_its_last_evaluations():
    steps = np.arange(25_000, 1_000_001, 25_000, dtype=float)  # xlong: an evaluation every 25k of 1M steps
    ret = np.full_like(steps, 50.0)
    ret[-4:] = [198.0, 403.0, 619.0, 0.0]  # 925k..1M: a final evaluation that lost the goal
    train = (np.arange(1000.0, 1_000_001.0, 1000.0), np.zeros(1000))
    run = report.RunData(dir=Path("."), task="diagonal_maze", variant="skill_critic", algo="skill_critic", seed=4,
                         pipeline="in-process", columns={"eval/return": (steps, ret), "episode/return": train})
    assert run.last("eval/return") == 0.0
    assert report.tail_mean(run, "eval/return") == pytest.approx((198 + 403 + 619 + 0) / 4)
    assert report.tail_mean(run, "eval/return", frac=0.05) == pytest.approx((619 + 0) / 2)
    assert math.isnan(report.tail_mean(run, "eval/success"))  # a metric the run never logged
    row = report.summarize([run])
    assert row["final eval return"] == "0.0" and row["eval return (last 10 %)"] == "305.0"


def test_a_runs_wall_clock_leaves_out_the_pauses_between_its_attempts():
    """Without the harness's done.json: the metrics' wall_time span, less a resume hours later."""
    first = 1_000.0 + 3.0 * np.arange(100)  # 100 rows 3 s apart, then the run stops ...
    second = first[-1] + 9 * 3600.0 + 3.0 * np.arange(100)  # ... and resumes nine hours later
    t = np.r_[first, second]
    steps = np.arange(len(t), dtype=float)

    def run(wall, done=None):
        return report.RunData(dir=Path("."), task="diagonal_maze", variant="v", algo="spirl", seed=0,
                              pipeline="in-process", columns={"wall_time": (steps[:len(wall)], wall)}, done=done)
    assert run(t).wall_seconds() == pytest.approx(3.0 * 198)
    assert run(first).wall_seconds() == pytest.approx(3.0 * 99)  # no pause: the whole span
    assert run(t, done={"wall_seconds": 1234.5}).wall_seconds() == 1234.5  # the harness's own sum wins
    assert math.isnan(run(t[:1]).wall_seconds())


def test_the_time_to_goal_curve_breaks_over_evaluations_that_missed_the_goal():
    evals = np.array([25_000.0, 50_000.0, 75_000.0, 100_000.0])
    hit = evals[[0, 3]]  # only the first and the last evaluation reached the goal

    def run(seed, times):
        return report.RunData(dir=Path("."), task="diagonal_maze", variant="v", algo="spirl", seed=seed,
                              pipeline="in-process", columns={"eval/return": (evals, np.r_[500.0, 0, 0, 600]),
                                                              "eval/time_to_goal": (hit, np.array(times))})
    runs = [run(0, [1300.0, 1000.0]), run(1, [1500.0, 1200.0])]
    steps, mean, lo, hi = report.on_evaluation_grid(report.seed_band(runs, "eval/time_to_goal"),
                                                    report.seed_band(runs, "eval/return")[0])
    assert steps.tolist() == evals.tolist()
    assert mean[[0, 3]].tolist() == [1400.0, 1100.0] and np.isnan(mean[1:3]).all()
    assert lo[[0, 3]].tolist() == [1300.0, 1000.0] and hi[[0, 3]].tolist() == [1500.0, 1200.0]
    assert np.isnan(lo[1:3]).all() and np.isnan(hi[1:3]).all()


def test_the_phase_table_spans_the_longest_run_of_a_report():
    """Quarters of the budget, or of a longer run's own schedule (an extended warm-up: 2M in a 1M budget)."""
    def run(variant, total, success_at):
        steps = np.arange(2000.0, total + 1, 2000.0)
        success = np.isin(steps, success_at).astype(float)
        return report.RunData(dir=Path("."), task="diagonal_maze", variant=variant, algo="spirl", seed=1,
                              pipeline="in-process", columns={"episode/success": (steps, success)},
                              done={"total_steps": total})
    budget = {"trainer": {"total_steps": 1_000_000}}
    short = run("spirl", 1_000_000, [600_000.0])
    long = run("spirl_w1m", 2_000_000, [1_600_000.0])
    table = report.phase_table({"a": [short, long]}, budget)
    head = next(line for line in table if line.startswith("| task"))
    assert "0-500k" in head and "1.5M-2M" in head
    rows = {line.split(" | ")[1]: line.split(" | ")[4:8] for line in table if line.startswith("| diagonal_maze")}
    assert rows == {"SPiRL": ["0/250", "1/250", "0/0", "0/0"], "spirl_w1m": ["0/250", "0/250", "0/250", "1/250"]}
    head = next(line for line in report.phase_table({"a": [short]}, budget) if line.startswith("| task"))
    assert "750k-1M" in head


def test_a_runs_setting_resolves_from_its_command_as_train_main_resolves_it():
    """Defaults, then the command's task overlay (found in this checkout if recorded elsewhere), then --set."""
    task_file = ROOT / "params" / "tasks" / "curvy_tunnel.yaml"
    defaults = yaml.safe_load((ROOT / "params" / "trainer.yaml").read_text())["trainer"]["ros__parameters"]
    assert defaults["task"] != "curvy_tunnel"  # so the overlay's value shows it was read

    def run(*args):
        return report.RunData(dir=Path("."), task="curvy_tunnel", variant="v", algo="skill_critic", seed=0,
                              pipeline="in-process", command=["python", "-m", "skill_critic_ros.train_main", *args])
    here = run("--params-file", str(task_file), "--set", "delta_a=40.0")
    assert report.run_setting(here, "delta_a") == 40.0 != defaults["delta_a"]
    assert report.run_setting(here, "task") == "curvy_tunnel"
    elsewhere = run("--params-file", "/elsewhere/params/tasks/curvy_tunnel.yaml")
    assert report.run_setting(elsewhere, "task") == "curvy_tunnel"
    assert report.run_setting(elsewhere, "delta_a") == defaults["delta_a"]
    assert report.run_setting(run(), "task") == defaults["task"]
    assert report.run_setting(run("--set", "no_such_parameter=1"), "delta_a") is None  # renamed since
    assert report.run_setting(report.RunData(dir=Path("."), task="t", variant="v", algo="sac", seed=0,
                                             pipeline="in-process"), "delta_a") is None  # no command recorded


def test_the_ll_plots_show_the_runs_whose_ll_learns_after_a_warm_up(tmp_path):
    steps = np.arange(1000.0, 4001.0, 1000.0)

    def run(variant, algo, seed, keys, command=None):
        return report.RunData(dir=Path("."), task="diagonal_maze", variant=variant, algo=algo, seed=seed,
                              pipeline="in-process", warmup_steps=2000 if algo != "sac" else None,
                              columns={k: (steps, np.ones_like(steps)) for k in ("episode/success", *keys)},
                              command=command)
    ll = ("ll/alpha", "ll/kl", "ll/q")
    runs = [run("skill_critic", "skill_critic", 0, ll, ["--set", "delta_a=40.0"]), run("spirl", "spirl", 0, ()),
            run("skill_critic_uniform", "skill_critic", 1, ("ll/alpha", "ll/q", "ll/log_pi")),
            run("sac", "sac", 2, ("ll/alpha", "ll/log_pi"))]  # a flat learner: no LL of a hierarchy
    paths = report.plot_ll_dynamics(report.group(runs), "diagonal_maze", tmp_path, "t")
    assert paths == [tmp_path / "ll_diagonal_maze_s0.png", tmp_path / "ll_diagonal_maze_s1.png"]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in paths)
    hl = report.plot_hl_dynamics(report.group(runs), "diagonal_maze", tmp_path, "t")
    assert hl == []  # none of these runs logged the HL's metrics


def test_report_writes_curves_trajectories_and_table(tiny):
    tmp = tiny["tmp"]
    # a run dir as the trainer node leaves it: metrics.csv + checkpoint (config inside), no harness files
    graph = tmp / "graph_run"
    shutil.copytree(tiny["runs"]["skill_critic"], graph)
    for name in ("run_info.json", "done.json", "attempts.jsonl", "train.log"):
        (graph / name).unlink()
    md = tmp / "BENCHMARKS.md"
    md.write_text("# Benchmarks\n\nintro kept\n")
    out = tmp / "report"
    args = ["--experiment", str(tiny["exp"]), "--budget", "tiny", "--root", str(tiny["root"]), "--out", str(out),
            "--benchmarks-md", str(md), "--extra-run", str(graph)]
    assert report.main(args) == 0
    for png in ("curves_diagonal_maze.png", "trajectories_diagonal_maze_s0.png", "hl_diagonal_maze_s0.png",
                "ll_diagonal_maze_s0.png"):
        assert (out / png).is_file() and (out / png).read_bytes()[:4] == b"\x89PNG"
    text = md.read_text()
    assert "intro kept" in text
    rows = [line for line in text.splitlines() if line.startswith("| diagonal_maze") and line.count("|") == 13]
    assert len(rows) == 3  # the results table: one row per (variant, pipeline)
    rollouts = [line for line in text.splitlines() if line.startswith("| diagonal_maze") and line.count("|") == 7]
    assert len(rollouts) == 3  # one final-policy rollout per run drawn on the trajectory plot
    assert all(line.rstrip().endswith("% |") for line in rollouts)  # with its diagonal share
    assert "the demonstrations score" in text  # and the demonstrations' share as the right-angle baseline
    assert any("| SAC | in-process |" in r for r in rows)
    assert any("| Skill-Critic | in-process |" in r for r in rows)
    assert any("| Skill-Critic | ros-graph |" in r for r in rows)
    assert all("| 300 |" in r for r in rows)  # env steps column
    # per run: training episodes that reached the goal per quarter of the budget, first success, LL state
    phases = [line for line in text.splitlines() if line.startswith("| diagonal_maze") and line.count("|") == 12]
    assert len(phases) == 3
    assert "| 0-75 | 75-150 | 150-225 | 225-300 |" in text
    sc = next(line for line in phases if "| Skill-Critic | in-process |" in line)
    run = report.load_run(tiny["runs"]["skill_critic"])
    s, v = run.series("episode/success")
    cells = [c.strip() for c in sc.split("|")[5:9]]
    assert cells == [f"{int(np.sum(v[(s > lo) & (s <= lo + 75)] > 0))}/{int(np.sum((s > lo) & (s <= lo + 75)))}"
                     for lo in (0, 75, 150, 225)]
    assert sum(int(c.split("/")[1]) for c in cells) == len(v)  # every training episode counted once
    assert f"KL {run.last('ll/kl'):.2f} / {run.last('ll/alpha'):.3g}" in sc
    ev = run.last("eval/return")
    assert sc.rstrip().endswith(f"| {ev:.0f} / {report.tail_mean(run, 'eval/return'):.0f} |")
    sac = next(line for line in phases if "| SAC |" in line)
    assert "log pi " in sac
    # re-running replaces the section instead of appending a second one
    assert report.main(args) == 0
    assert md.read_text().count("<!-- report:tiny:tiny begin -->") == 1


def test_report_regenerates_from_its_archive_when_the_runs_are_gone(tiny, tmp_path):
    # runs/ (checkpoints, datasets) is not in git: a later session or another machine has only the
    # archive the report keeps in its output folder, and must get the same table and figures from it
    live = tmp_path / "runs"
    shutil.copytree(tiny["root"], live)
    graph = tmp_path / "graph_run"  # a trainer-node run: no harness files, its config in the checkpoint
    shutil.copytree(tiny["runs"]["skill_critic"], graph)
    for name in ("run_info.json", "done.json", "attempts.jsonl", "train.log"):
        (graph / name).unlink()
    out, md = tmp_path / "report", tmp_path / "BENCHMARKS.md"
    common = ["--experiment", str(tiny["exp"]), "--budget", "tiny", "--out", str(out), "--benchmarks-md", str(md)]
    assert report.main([*common, "--root", str(live), "--extra-run", str(graph)]) == 0
    first = (out / "results.md").read_text()
    archive = out / "runs" / "diagonal_maze"
    assert sorted(p.name for p in archive.iterdir()) == ["sac_s0", "skill_critic_ros_graph_s0", "skill_critic_s0"]
    assert all((d / "final_rollout.npz").is_file() for d in archive.iterdir())  # every run is drawn here
    assert "the demonstrations score" in first
    # the Stage 1 the runs used is fingerprinted by content, so a Stage 1 rebuilt later can be checked against it
    stage1 = json.loads((out / "stage1.json").read_text())
    skills = tiny["root"] / "stage1" / "tiny" / "pretrain" / "skills.pt"
    assert stage1["dataset_fingerprint"] == load_dataset(tiny["root"] / "stage1" / "tiny" / "demos.h5").fingerprint()
    assert stage1["skill_weights_sha256"] == report.skill_weights_sha256(skills)
    assert len(stage1["dataset_fingerprint"]) == len(stage1["skill_weights_sha256"]) == 64
    # the machine is gone: no runs, no checkpoints, no Stage 1 dataset
    shutil.rmtree(live)
    shutil.rmtree(graph)
    dataset = tiny["root"] / "stage1" / "tiny" / "demos.h5"  # the path the runs' commands name
    hidden = dataset.with_name("demos.h5.hidden")
    dataset.rename(hidden)
    try:
        assert report.main([*common, "--root", str(live)]) == 0
    finally:
        hidden.rename(dataset)
    assert (out / "results.md").read_text() == first
    assert (out / "trajectories_diagonal_maze_s0.png").read_bytes()[:4] == b"\x89PNG"
    # --no-archive reads only runs/: nothing there now
    assert report.main([*common, "--root", str(live), "--no-archive"]) == 2


def test_the_report_keeps_an_unfinished_run_out_of_its_table_and_figures(tiny, tmp_path, capsys):
    # a run stopped before its total_steps (no done.json): its last evaluation is not a final policy's, so
    # averaging it into the final returns would report a partial run as a result; it is listed apart instead
    live = tmp_path / "runs"
    shutil.copytree(tiny["root"], live)

    def stop_at(run_dir: Path, step: int) -> None:  # as if the run had been stopped at ``step``
        (run_dir / "done.json").unlink()
        lines = (run_dir / "metrics.csv").read_text().splitlines(keepends=True)
        (run_dir / "metrics.csv").write_text(lines[0] + "".join(x for x in lines[1:] if float(x.split(",")[0]) <= step))

    stopped = live / "tiny" / "tiny" / "diagonal_maze" / "skill_critic_s0"
    stop_at(stopped, 200)
    run = report.load_run(stopped)
    assert run.planned_steps == 300 and run.last_step() == 200 and run.is_unfinished()
    assert not report.load_run(tiny["runs"]["skill_critic"]).is_unfinished()  # done.json: finished
    assert not dataclasses.replace(run, planned_steps=None).is_unfinished()  # nothing planned is known
    out, md = tmp_path / "report", tmp_path / "BENCHMARKS.md"
    common = ["--experiment", str(tiny["exp"]), "--budget", "tiny", "--root", str(live), "--out", str(out),
              "--benchmarks-md", str(md)]
    capsys.readouterr()
    assert report.main(common) == 0
    assert "1 unfinished run left out of the table and figures: skill_critic_s0 (in-process, 200/300 steps)" \
        in capsys.readouterr().err
    text = (out / "results.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| diagonal_maze") and line.count("|") == 13]
    assert [r.split("|")[2].strip() for r in rows] == ["SAC"]  # the results table: the finished run only
    assert "Unfinished runs" in text
    listed = [line for line in text.splitlines() if line.startswith("| diagonal_maze") and line.count("|") == 9]
    assert len(listed) == 1 and listed[0].startswith("| diagonal_maze | Skill-Critic | in-process | 0 | 200/300 |")
    ev = run.last("eval/return")
    assert listed[0].rstrip().endswith(f"| {ev:.0f} |")
    assert not (out / "hl_diagonal_maze_s0.png").exists()  # the HL/LL figures draw only Skill-Critic: none here
    # its metrics are archived all the same, without a done marker, so a session that finishes it reports it
    kept = out / "runs" / "diagonal_maze" / "skill_critic_s0"
    assert (kept / "metrics.csv").read_bytes() == (stopped / "metrics.csv").read_bytes()
    assert not (kept / "done.json").exists()
    # --include-unfinished: in the table as if finished, and still named as unfinished
    assert report.main([*common, "--include-unfinished"]) == 0
    text = (out / "results.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| diagonal_maze") and line.count("|") == 13]
    assert sorted(r.split("|")[2].strip() for r in rows) == ["SAC", "Skill-Critic"]
    assert "reported above as if finished" in text and (out / "hl_diagonal_maze_s0.png").is_file()
    # every run unfinished: a clear error, not an empty report
    stop_at(live / "tiny" / "tiny" / "diagonal_maze" / "sac_s0", 250)
    assert report.main([*common, "--no-archive"]) == 2
    assert "every run is unfinished" in capsys.readouterr().err


def test_the_harness_archives_its_runs_so_that_the_report_outlives_runs(tiny, tmp_path, capsys):
    # run --archive OUT: each run's metrics, run_info and done marker are copied into the report folder's run
    # archive as the runs go (here: runs finished earlier, archived on the next invocation), so a machine
    # that is gone before the report was made loses no curve or table
    out = tmp_path / "report"
    assert experiments.RunArchive(out).runs_dir == out / report.ARCHIVE_DIR  # the folder the report reads
    rc = experiments.main(["run", str(tiny["exp"]), *tiny["base"], "--workers", "2", "--archive", str(out)])
    assert rc == 0
    for name, d in tiny["runs"].items():
        dest = out / "runs" / "diagonal_maze" / f"{name}_s0"
        for f in ("metrics.csv", "run_info.json", "done.json"):
            assert (dest / f).read_bytes() == (d / f).read_bytes(), f
    skills = tiny["root"] / "stage1" / "tiny" / "pretrain" / "skills.pt"
    assert json.loads((out / "stage1.json").read_text())["skill_weights_sha256"] == report.skill_weights_sha256(skills)
    # the report from the archive alone: both runs in its table
    md = tmp_path / "BENCHMARKS.md"
    assert report.main(["--experiment", str(tiny["exp"]), "--budget", "tiny", "--root", str(tmp_path / "gone"),
                        "--out", str(out), "--benchmarks-md", str(md), "--no-trajectories"]) == 0
    table = (out / "results.md").read_text()
    assert "| diagonal_maze | Skill-Critic | in-process | 0 | 300 |" in table
    assert "| diagonal_maze | SAC | in-process | 0 | 300 |" in table
    # a rerun of the same run on a new machine, shorter so far, does not replace the archived one ...
    exp = experiments.load_experiment(str(tiny["exp"]))
    root2 = tmp_path / "runs2"
    _, runs2 = experiments.plan_runs(exp, exp.budget("tiny"), root2)
    sac2 = next(r for r in runs2 if r.variant.name == "sac")
    sac2.dir.mkdir(parents=True)
    lines = (tiny["runs"]["sac"] / "metrics.csv").read_text().splitlines(keepends=True)
    (sac2.dir / "metrics.csv").write_text("".join(lines[: len(lines) // 2]) + "12")  # the trainer mid-line
    archive = experiments.RunArchive(out)
    before = (out / "runs" / "diagonal_maze" / "sac_s0" / "metrics.csv").read_bytes()
    assert not archive.copy(sac2)
    assert (out / "runs" / "diagonal_maze" / "sac_s0" / "metrics.csv").read_bytes() == before
    # ... and in an empty archive it is copied up to its last whole line, without a done marker
    fresh = experiments.RunArchive(tmp_path / "fresh")
    assert fresh.copy(sac2) and not fresh.copy(sac2)  # the second call: nothing new logged
    kept = fresh.path(sac2)
    assert (kept / "metrics.csv").read_text() == "".join(lines[: len(lines) // 2])
    assert not (kept / "done.json").exists()
    # an archive of another Stage 1 model: the harness refuses to mix its runs in, and starts none
    other = tmp_path / "other"
    atomic_write_json(other / "stage1.json", {"skill_weights_sha256": "0" * 64})
    capsys.readouterr()
    rc = experiments.main(["run", str(tiny["exp"]), *tiny["base"], "--workers", "2", "--archive", str(other)])
    assert rc == 1
    assert "another Stage 1 model" in capsys.readouterr().out
    assert not (other / "runs").exists()


def test_stage1_fingerprints_survive_a_rebuild_and_a_different_stage1_is_not_mixed_in(tiny, tmp_path):
    stage1 = tiny["root"] / "stage1" / "tiny"
    # a rebuild writes other bytes (the dataset's 'created' time, the checkpoint's meta), not other content
    rebuilt = tmp_path / "rebuilt"
    shutil.copytree(stage1, rebuilt)
    with h5py.File(rebuilt / "demos.h5", "r+") as f:
        f.attrs["created"] = "2000-01-01T00:00:00+00:00"
    ck = safe_torch_load(rebuilt / "pretrain" / "skills.pt")
    ck["meta"]["rebuilt"] = "in another session"
    atomic_torch_save(ck, rebuilt / "pretrain" / "skills.pt")
    for name in ("demos.h5", "pretrain/skills.pt"):
        assert (rebuilt / name).read_bytes() != (stage1 / name).read_bytes()
    assert load_dataset(rebuilt / "demos.h5").fingerprint() == load_dataset(stage1 / "demos.h5").fingerprint()
    assert report.skill_weights_sha256(rebuilt / "pretrain" / "skills.pt") == report.skill_weights_sha256(
        stage1 / "pretrain" / "skills.pt")
    # ... while other weights are another Stage 1
    weight = next(k for k, v in ck["state_dict"].items() if v.is_floating_point())
    ck["state_dict"][weight] += 1e-3
    atomic_torch_save(ck, rebuilt / "pretrain" / "skills.pt")
    assert report.skill_weights_sha256(rebuilt / "pretrain" / "skills.pt") != report.skill_weights_sha256(
        stage1 / "pretrain" / "skills.pt")
    # an archive made from another Stage 1 is not mixed with runs of this one: the report stops, writes nothing
    out, md = tmp_path / "report", tmp_path / "BENCHMARKS.md"
    common = ["--experiment", str(tiny["exp"]), "--budget", "tiny", "--out", str(out), "--benchmarks-md", str(md),
              "--no-trajectories"]
    assert report.main([*common, "--root", str(tiny["root"])]) == 0
    live = tmp_path / "runs"  # one of the two runs only: the other comes from the archive
    shutil.copytree(tiny["root"], live)
    shutil.rmtree(live / "tiny" / "tiny" / "diagonal_maze" / "sac_s0")
    info = json.loads((out / "stage1.json").read_text())
    assert report.main([*common, "--root", str(live)]) == 0  # the same Stage 1: merged
    atomic_write_json(out / "stage1.json", {**info, "skill_weights_sha256": "0" * 64})
    before = {p: p.read_bytes() for p in (md, *out.rglob("*")) if p.is_file()}
    assert report.main([*common, "--root", str(live)]) == 2
    assert {p: p.read_bytes() for p in (md, *out.rglob("*")) if p.is_file()} == before
    # an archive-only report (no runs in --root) keeps the archive's Stage 1 record, even while runs/ holds
    # a Stage 1 rebuilt since: that one is not the archived runs'
    assert report.main([*common, "--root", str(tmp_path / "empty")]) == 0
    assert (out / "stage1.json").read_bytes() == before[out / "stage1.json"]


def test_runs_that_name_one_stage1_by_two_paths_report_as_one_and_other_contents_do_not(tiny, tmp_path):
    # seeds of one Stage 1 build run under two roots: one names the demonstrations through a symlink (what
    # --stage1-demos makes) and a copy of the skills (what --stage1-skills makes); the report is one Stage 1
    stage1 = tiny["root"] / "stage1" / "tiny"
    other = tmp_path / "other_stage1"
    (other / "pretrain").mkdir(parents=True)
    (other / "demos.h5").symlink_to(stage1 / "demos.h5")
    shutil.copyfile(stage1 / "pretrain" / "skills.pt", other / "pretrain" / "skills.pt")
    view = tmp_path / "view"
    shutil.copytree(tiny["root"] / "tiny", view / "tiny")
    moved = view / "tiny" / "tiny" / "diagonal_maze" / "sac_s0" / "run_info.json"
    info = json.loads(moved.read_text())
    info["command"] = [str(t).replace(str(stage1), str(other)) for t in info["command"]]
    assert f"dataset={other / 'demos.h5'}" in info["command"]
    atomic_write_json(moved, info)
    out, md = tmp_path / "report", tmp_path / "BENCHMARKS.md"
    common = ["--experiment", str(tiny["exp"]), "--budget", "tiny", "--out", str(out), "--benchmarks-md", str(md),
              "--root", str(view)]
    assert report.main(common) == 0
    record = json.loads((out / "stage1.json").read_text())
    assert record["dataset_fingerprint"] == load_dataset(stage1 / "demos.h5").fingerprint()
    assert record["skill_weights_sha256"] == report.skill_weights_sha256(stage1 / "pretrain" / "skills.pt")
    assert math.isfinite(record["demo_diagonal_share"])
    assert "the demonstrations score" in (out / "results.md").read_text()
    # other skill weights under the second path: the runs name two Stage 1 models, so none is recorded
    ck = safe_torch_load(other / "pretrain" / "skills.pt")
    weight = next(k for k, v in ck["state_dict"].items() if v.is_floating_point())
    ck["state_dict"][weight] += 1e-3
    atomic_torch_save(ck, other / "pretrain" / "skills.pt")
    shutil.rmtree(out)
    assert report.main(common) == 0
    record = json.loads((out / "stage1.json").read_text())
    assert record["dataset_fingerprint"] == load_dataset(stage1 / "demos.h5").fingerprint()
    assert "skill_weights_sha256" not in record and "skill_checkpoint" not in record
    # other demonstrations under the second path: no Stage 1 is named, so no record and no demonstrations' share
    (other / "demos.h5").unlink()
    shutil.copyfile(stage1 / "demos.h5", other / "demos.h5")
    with h5py.File(other / "demos.h5", "r+") as f:
        f["rewards"][0] += 1.0
    shutil.rmtree(out)
    assert report.main(common) == 0
    assert not (out / "stage1.json").exists()


def test_a_pinned_stage1_checkpoint_replaces_pretraining_and_is_checked(tiny, tmp_path):
    """--stage1-skills: the seeds of one Stage 1 build in several sessions (runs/ does not outlive a machine)."""
    made = tiny["root"] / "stage1" / "tiny" / "pretrain" / "skills.pt"
    pinned = tmp_path / "archive" / "skills.pt"
    pinned.parent.mkdir()
    shutil.copyfile(made, pinned)
    root = tmp_path / "runs"
    common = ["run", str(tiny["exp"]), "--budget", "tiny", "--root", str(root), "--stage1-skills", str(pinned),
              "--workers", "1", "--progress-interval", "1", "--variants", "skill_critic"]
    assert experiments.main([*common, "--set", "total_steps=100"]) == 0
    stage1 = root / "stage1" / "tiny"
    log = (stage1 / "stage1.log").read_text()
    assert log.count("$ ") == 1 and "sim_bridge.demos" in log and "pretrain_main" not in log  # collected only
    assert report.skill_weights_sha256(stage1 / "pretrain" / "skills.pt") == report.skill_weights_sha256(pinned)
    done = json.loads((stage1 / "done.json").read_text())
    assert done["restored_from"] == str(pinned.resolve())
    assert done["skill_weights_sha256"] == report.skill_weights_sha256(pinned)
    run = root / "tiny" / "tiny" / "diagonal_maze" / "skill_critic_s0"
    assert json.loads((run / "done.json").read_text())["env_steps"] == 100
    assert f"skill_checkpoint={stage1 / 'pretrain' / 'skills.pt'}" in json.loads(
        (run / "run_info.json").read_text())["command"]

    # another build in the same root is refused before any run starts
    ck = safe_torch_load(pinned)
    weight = next(k for k, v in ck["state_dict"].items() if v.is_floating_point())
    ck["state_dict"][weight] += 1e-3
    other = tmp_path / "other" / "skills.pt"
    other.parent.mkdir()
    atomic_torch_save(ck, other)
    steps_before = last_step(run)
    argv = [*common[:7], str(other), *common[8:], "--set", "total_steps=150"]
    assert experiments.main(argv) == 1
    assert last_step(run) == steps_before and report.skill_weights_sha256(
        stage1 / "pretrain" / "skills.pt") == report.skill_weights_sha256(pinned)

    # a checkpoint pretrained on other demonstrations, or with other settings than the budget's: refused,
    # with the reason, and no skills.pt is written
    lines: list[str] = []
    budget = experiments.load_experiment(str(tiny["exp"])).budget("tiny")
    for change, reason in ((("dataset_fingerprint", "f" * 64), "fingerprint " + "f" * 64),
                           (("epochs", 7), "pretrain epochs: the budget says 1, the checkpoint used 7")):
        bad = safe_torch_load(pinned)
        if change[0] == "epochs":
            bad["meta"]["params"]["epochs"] = change[1]
        else:
            bad["meta"][change[0]] = change[1]
        atomic_torch_save(bad, tmp_path / "bad.pt")
        fresh = tmp_path / f"fresh_{change[0]}"
        s1 = experiments.Stage1(fresh, budget, pinned=tmp_path / "bad.pt")
        assert s1.ensure(lines.append) is False
        assert reason in lines[-1] and not s1.skills.exists() and not s1.done_path.exists()
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    s1 = experiments.Stage1(tmp_path / "fresh_junk", budget, pinned=tmp_path / "junk.pt")
    assert s1.ensure(lines.append) is False and "unreadable" in lines[-1] and not s1.skills.exists()
    assert experiments.main([*common[:7], str(tmp_path / "missing.pt"), *common[8:]]) == 2


def test_pinned_demonstrations_replace_collection_and_are_checked(tiny, tmp_path):
    """--stage1-demos: demonstrations collected once (the paper's 85k take ~21 min here) used by another root."""
    from sim_bridge import demos as demos_cli

    made = tiny["root"] / "stage1" / "tiny"
    demos = made / "demos.h5"
    common = ["run", str(tiny["exp"]), "--budget", "tiny", "--stage1-demos", str(demos), "--workers", "1",
              "--progress-interval", "1", "--variants", "skill_critic", "--set", "total_steps=100"]
    root = tmp_path / "runs"
    assert experiments.main([*common, "--root", str(root)]) == 0
    stage1 = root / "stage1" / "tiny"
    log = (stage1 / "stage1.log").read_text()
    assert log.count("$ ") == 1 and "pretrain_main" in log and "sim_bridge.demos" not in log  # pretrained only
    assert (stage1 / "demos.h5").is_symlink() and (stage1 / "demos.h5").samefile(demos)
    assert json.loads((stage1 / "done.json").read_text())["demos_from"] == str(demos.resolve())
    # the budget's pretraining on the same data: the skills of the root that collected it
    assert report.skill_weights_sha256(stage1 / "pretrain" / "skills.pt") == report.skill_weights_sha256(
        made / "pretrain" / "skills.pt")
    run = root / "tiny" / "tiny" / "diagonal_maze" / "skill_critic_s0"
    assert json.loads((run / "done.json").read_text())["env_steps"] == 100

    # both pinned: nothing of Stage 1 is run
    both = tmp_path / "both"
    assert experiments.main([*common, "--root", str(both), "--stage1-skills", str(made / "pretrain" / "skills.pt")]) == 0
    assert not (both / "stage1" / "tiny" / "stage1.log").exists()
    assert json.loads((both / "tiny" / "tiny" / "diagonal_maze" / "skill_critic_s0" / "done.json").read_text()
                      )["env_steps"] == 100

    # demonstrations collected with other settings: refused with every reason, nothing is linked or marked done
    other = tmp_path / "other.h5"
    collect = {**TINY["budgets"]["tiny"]["collect_demos"], "seed": 1, "num_trajectories": 3, "out": str(other),
               "progress": False}
    assert demos_cli.main(experiments.set_args(collect)) == 0
    budget = experiments.load_experiment(str(tiny["exp"])).budget("tiny")
    lines: list[str] = []
    s1 = experiments.Stage1(tmp_path / "fresh", budget, pinned_demos=other)
    assert s1.ensure(lines.append) is False
    assert "seed: the budget's collection records 0, the file 1" in lines[-1]
    assert "num_trajectories: the budget says 6, the file holds 3 episodes" in lines[-1]
    assert not s1.demos.exists() and not s1.demos.is_symlink() and not s1.done_path.exists()
    # a root whose Stage 1 was made from other demonstrations keeps them, and says so
    before = load_dataset(demos).fingerprint()
    s1 = experiments.Stage1(tiny["root"], budget, pinned_demos=other)
    assert s1.ensure(lines.append) is False and "holds other demonstrations" in lines[-1]
    assert not demos.is_symlink() and load_dataset(demos).fingerprint() == before
    assert experiments.Stage1(tiny["root"], budget, pinned_demos=demos).ensure(lines.append) is True
    s1 = experiments.Stage1(root, budget, pinned_demos=other)  # its demos.h5 is a link to the pinned file
    assert s1.ensure(lines.append) is False and "holds other demonstrations" in lines[-1]
    assert s1.demos.resolve() == demos.resolve()
    # a root whose linked file is gone: its Stage 1 is not done, and is made again from the pinned file
    gone = tmp_path / "gone"
    shutil.copytree(root / "stage1", gone / "stage1", symlinks=True)
    (gone / "stage1" / "tiny" / "demos.h5").unlink()
    (gone / "stage1" / "tiny" / "demos.h5").symlink_to(tmp_path / "moved.h5")  # dangling
    s1 = experiments.Stage1(gone, budget, pinned_demos=other)
    assert not s1.is_done() and s1.ensure(lines.append) is False and "do not fit" in lines[-1]
    s1 = experiments.Stage1(gone, budget, pinned_demos=demos)
    assert s1.ensure(lines.append) is True and s1.demos.samefile(demos)
    assert "pretrain_main" in (gone / "stage1" / "tiny" / "stage1.log").read_text().split("$ ")[-1]
    (tmp_path / "junk.h5").write_bytes(b"not a dataset")
    s1 = experiments.Stage1(tmp_path / "fresh_junk", budget, pinned_demos=tmp_path / "junk.h5")
    assert s1.ensure(lines.append) is False and "unreadable" in lines[-1] and not s1.done_path.exists()
    assert experiments.main([*common, "--root", str(tmp_path / "x"), "--stage1-demos", str(tmp_path / "no.h5")]) == 2


def test_eval_run_repeats_the_final_evaluation_and_extends_it(tiny, capsys, tmp_path):
    """benchmarks/eval_run.py: the final policies on more episodes; its first ones are the run's final evaluation."""
    from benchmarks import eval_run

    d = tiny["runs"]["skill_critic"]
    m = report.read_metrics(d / "metrics.csv")
    (steps, returns), (_, success) = m["eval/return"], m["eval/success"]
    assert steps[-1] == 300
    r = eval_run.eval_run(d, episodes=3)
    assert r["env_steps"] == 300 and r["eval_episodes"] == 1 and len(r["returns"]) == 3
    assert r["returns"][0] == pytest.approx(returns[-1], abs=1e-9)
    assert r["successes"][0] == (success[-1] > 0.5)
    xy, ret = report.final_policy_trajectory(d)  # the report's trajectory is the first evaluation episode
    np.testing.assert_array_equal(r["xy"], xy)
    assert ret == r["returns"][0] and xy.shape == (101, 2)  # 100-step episodes: the start and 100 positions
    png = tmp_path / "routes.png"
    assert eval_run.main([str(d), "--episodes", "1", "--modes", "mean", "sample", "--plot", str(png)]) == 0
    assert png.stat().st_size > 10_000
    capsys.readouterr()
    assert eval_run.main([str(d), "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "| skill_critic_s0 | skill_critic | mean | 0 | 300 |" in out and "/2 |" in out
    assert eval_run.main([str(d), "--episodes", "2", "--modes", "mean", "sample"]) == 0
    rows = [r for r in capsys.readouterr().out.splitlines() if r.startswith("| skill_critic_s0 |")]
    assert [r.split(" | ")[2] for r in rows] == ["mean", "sample"]
    assert eval_run.eval_run(d, 2, "sample")["mode"] == "sample"
    with pytest.raises(SystemExit):
        eval_run.main([str(d), "--episodes", "0"])


def test_eval_run_takes_one_level_from_another_checkpoint_of_the_same_run(tiny, tmp_path):
    """eval_run --hl-from / --ll-from: that level's weights come from the other checkpoint, the other
    level's stay the run's; a checkpoint of another algorithm is refused."""
    import torch

    from benchmarks import eval_run
    from skill_critic_ros.core.io import atomic_torch_save, safe_torch_load

    d = tiny["runs"]["skill_critic"]
    state = safe_torch_load(d / "checkpoint.pt")
    shifted = safe_torch_load(d / "checkpoint.pt")
    for level in ("hl", "ll"):
        for k, v in shifted["learner"]["agent"][level].items():
            if v.is_floating_point():
                shifted["learner"]["agent"][level][k] = v + 1.0
    other = tmp_path / "other.pt"
    atomic_torch_save(shifted, other)
    _, cfg, env, agent = report.final_agent(d / "checkpoint.pt")
    env.close()
    own = agent.state_dict()
    eval_run.load_level(agent, cfg, "hl", other)
    for k, v in agent.hl_state_dict().items():
        assert torch.equal(v, shifted["learner"]["agent"]["hl"][k]), k
        assert torch.equal(v, own["hl"][k]) != v.is_floating_point(), k  # the weights moved, index buffers not
    for k, v in agent.ll_state_dict().items():
        assert torch.equal(v, own["ll"][k]), k
    eval_run.load_level(agent, cfg, "ll", other)
    for k, v in agent.ll_state_dict().items():
        assert torch.equal(v, shifted["learner"]["agent"]["ll"][k]), k
    with pytest.raises(ValueError, match="algo"):
        eval_run.load_level(agent, cfg, "hl", tiny["runs"]["sac"])
    assert eval_run.main([str(d), "--episodes", "1", "--hl-from", str(tiny["runs"]["sac"])]) == 2  # said, not raised
    r = eval_run.eval_run(d, 1, hl_from=other)
    assert r["run"] == f"skill_critic_s0 (HL from {tmp_path.name}/other.pt)" and state["env_steps"] == r["env_steps"]
    assert eval_run.eval_run(d, 1, ll_from=d)["run"] == "skill_critic_s0 (LL from skill_critic_s0)"


def test_archive_prefers_the_longer_run_and_drops_a_stale_rollout(tiny, tmp_path):
    out, md = tmp_path / "report", tmp_path / "BENCHMARKS.md"
    common = ["--experiment", str(tiny["exp"]), "--budget", "tiny", "--out", str(out), "--benchmarks-md", str(md)]
    assert report.main([*common, "--root", str(tiny["root"])]) == 0
    archived = out / "runs" / "diagonal_maze" / "skill_critic_s0"
    full = report.load_run(archived)
    assert full.last_step() == 300 and full.done is not None
    # a restarted run in a new runs/ that has only got to step 100: the archived 300-step run stays in the table
    short = tmp_path / "short"
    run = short / "tiny" / "tiny" / "diagonal_maze" / "skill_critic_s0"
    run.mkdir(parents=True)
    rows = (tiny["runs"]["skill_critic"] / "metrics.csv").read_text().splitlines()
    kept = [rows[0]] + [r for r in rows[1:] if float(r.split(",")[0]) <= 100]
    assert 1 < len(kept) < len(rows)
    (run / "metrics.csv").write_text("\n".join(kept) + "\n")
    shutil.copy(tiny["runs"]["skill_critic"] / "run_info.json", run / "run_info.json")
    merged = report.merge_runs(report.find_runs(short / "tiny" / "tiny"), [full])
    assert len(merged) == 1 and merged[0].dir == archived
    # the archived rollout belongs to step 300; a run archived at another step does not reuse it
    assert report.archived_rollout(archived, 300) is not None
    assert report.archived_rollout(archived, 100) is None
    report.write_archive(report.load_run(run), archived, None)
    assert not (archived / "final_rollout.npz").exists() and report.load_run(archived).last_step() == 100
    assert not (archived / "done.json").exists()  # the unfinished run has no done marker


def test_progress_of_a_run_about_to_resume_starts_at_its_checkpoint(tiny, tmp_path):
    """A partial run resumes at its checkpoint and drops the newer metrics rows: the harness's progress
    line starts from there (otherwise its first rate is negative)."""
    import torch

    exp = experiments.load_experiment(str(tiny["exp"]))
    run = experiments.plan_runs(exp, exp.budget("tiny"), tmp_path / "runs", variants=["sac"])[1][0]
    shutil.copytree(tiny["runs"]["sac"], run.dir)
    assert run.steps_run() == run.steps_run(resuming=True) == 300  # done
    (run.dir / "done.json").unlink()
    torch.save({"env_steps": 150}, run.dir / "checkpoint.pt")  # checkpointed at 150, logged to 300
    assert (run.steps_run(), run.steps_run(resuming=True)) == (300, 150)
    (run.dir / "checkpoint.pt").unlink()  # no checkpoint: it restarts from step 0
    assert run.steps_run(resuming=True) == 0


def test_a_failing_run_is_reported_and_the_others_still_count(tiny):
    broken = dict(TINY, variants=[*TINY["variants"],
                                  {"name": "bad_gamma", "task": "diagonal_maze", "algo": "sac", "set": {"gamma": 5.0}}])
    f = tiny["tmp"] / "tiny_broken.yaml"
    f.write_text(yaml.safe_dump(broken))
    rc = experiments.main(["run", str(f), *tiny["base"], "--workers", "2"])
    assert rc == 1
    bad = tiny["root"] / "tiny" / "tiny" / "diagonal_maze" / "bad_gamma_s0"
    assert attempts(bad)[-1]["rc"] == 2 and not (bad / "done.json").exists()
    assert "gamma" in (bad / "train.log").read_text()  # the train CLI names the bad parameter
    for d in tiny["runs"].values():
        assert (d / "done.json").is_file()


def test_fork_variants_start_at_their_sources_warmup_checkpoint(tiny):
    """fork_from: the source keeps its warm-up checkpoint, the fork waits for it, starts there with its own
    LL settings (train_main --fork-from), and carries the source's warm-up rows in its metrics."""
    source = {"name": "sc_src", "task": "diagonal_maze", "algo": "skill_critic", "set": {"warmup_checkpoint": True}}
    fork = {"name": "sc_fork", "task": "diagonal_maze", "algo": "skill_critic", "fork_from": "sc_src",
            "set": {"delta_a": 3.0}}
    spirl_fork = {"name": "sp_fork", "task": "diagonal_maze", "algo": "spirl", "fork_from": "sc_src"}
    spirl = {"name": "sp", "task": "diagonal_maze", "algo": "spirl"}
    f = tiny["tmp"] / "tiny_fork.yaml"
    f.write_text(yaml.safe_dump(dict(TINY, name="tinyfork", variants=[fork, source, spirl_fork, spirl])))
    exp = experiments.load_experiment(str(f))
    _, runs = experiments.plan_runs(exp, exp.budget("tiny"), tiny["root"], variants=["sc_fork"])
    assert [r.variant.name for r in runs] == ["sc_src", "sc_fork"]  # the source is planned, and first
    cmd = runs[1].command()
    assert cmd[-2:] == ["--fork-from", str(runs[0].dir / "checkpoint_warmup.pt")]
    assert experiments.main(["run", str(f), *tiny["base"], "--workers", "2",
                             "--variants", "sc_fork", "sp_fork", "sp"]) == 0
    import csv

    # SPiRL continuing Skill-Critic's warm-up is the SPiRL run from step 0 (experiment "paired"), in every
    # value after the fork (the fork's header is its source's: blank LL columns)
    sp_dir = runs[0].dir.parent
    assert metric_rows(sp_dir / "sp_fork_s0", 100) == metric_rows(sp_dir / "sp_s0", 100)
    assert metric_rows(sp_dir / "sp_s0", 100)
    src_dir, fork_dir = runs[0].dir, runs[1].dir
    assert (src_dir / "checkpoint_warmup.pt").is_file() and (fork_dir / "done.json").is_file()
    assert "forked from" in (fork_dir / "train.log").read_text()
    info = json.loads((fork_dir / "run_info.json").read_text())
    assert info["fork_from"] == str(src_dir / "checkpoint_warmup.pt")
    with open(src_dir / "metrics.csv") as a, open(fork_dir / "metrics.csv") as b:
        rows_a, rows_b = list(csv.DictReader(a)), list(csv.DictReader(b))
    warm = [r for r in rows_a if int(float(r["step"])) <= 100]  # hl_warmup_steps of the tiny budget
    assert [r["step"] for r in rows_b[:len(warm)]] == [r["step"] for r in warm]
    assert [r.get("hl/q") for r in rows_b[:len(warm)]] == [r.get("hl/q") for r in warm]
    assert int(float(rows_b[-1]["step"])) == 300
    # definitions: unknown keys, a source that is missing, a fork itself, or keeps no warm-up checkpoint
    for variants, match in (([dict(source, fork="x")], "unknown keys"),
                            ([dict(fork, fork_from="nope"), source], "must name a variant"),
                            ([fork, dict(source, set={})], "warmup_checkpoint"),
                            ([dict(fork, algo="sac"), source], "only skill_critic, spirl, reskill"),
                            ([fork, dict(source, algo="spirl")], "from skill_critic variants")):
        f.write_text(yaml.safe_dump(dict(TINY, variants=variants)))
        with pytest.raises(experiments.DefinitionError, match=match):
            experiments.load_experiment(str(f))
    # progress counts a fork's own steps only: those after its fork point; the source, asked for only as
    # one, those up to it
    assert (runs[0].steps_to_run(), runs[1].steps_to_run()) == (100, 200) and runs[1].steps_run() == 200
    for name in ("fork", "paired"):  # the shipped fork experiments load
        assert any(v.fork_from for v in experiments.load_experiment(name).variants)


def test_the_shipped_paired_experiment_runs_curvy_tunnel_at_the_diagonal_maze_1m_1m_schedule(tmp_path):
    """paired.yaml's Curvy Tunnel set (the five, and the Q^a-target ablation that the paper's Fig. 6 runs there)
    is its Diagonal Maze 1M + 1M set with the task changed: tunnel_<name>
    has the maze variant's algorithm, settings and fork (tunnel_ too). The maze commands keep planning only
    the maze; planned for the tunnel, every fork continues the tunnel's own warm-up (the 500k source, its
    extension to 1M) and nothing of the maze is planned."""
    exp = experiments.load_experiment("paired")
    maze = {v.name: v for v in exp.variants if v.task == "diagonal_maze"}
    tunnel = [v for v in exp.variants if v.task == "curvy_tunnel"]
    base = ["skill_critic_refobs_w1m", "spirl_refobs_w1m", "reskill_refobs_w1m", "sac_2m", "bc_sac_2m",
            "skill_critic_refobs_w1m_qa_indep"]  # the five, and Fig. 6's Q^a-target ablation (the paper's is on the tunnel)
    wanted = [f"tunnel_{n}" for n in base]
    assert {"tunnel_skill_critic_refobs", *wanted} == {v.name for v in tunnel}
    assert {"skill_critic", "spirl", "reskill", "sac", "bc_sac"} == {v.algo for v in tunnel}
    for v in tunnel:
        twin = maze[v.name.removeprefix("tunnel_")]
        assert (v.algo, v.overrides) == (twin.algo, twin.overrides), v.name
        assert v.fork_from == (f"tunnel_{twin.fork_from}" if twin.fork_from else ""), v.name
    budget = exp.budget("xlong_data85k")
    _, maze_runs = experiments.plan_runs(exp, budget, tmp_path, seeds=[0], variants=base)
    assert {r.variant.task for r in maze_runs} == {"diagonal_maze"}
    _, runs = experiments.plan_runs(exp, budget, tmp_path, seeds=[0], variants=wanted)
    by = {r.variant.name: r for r in runs}
    assert set(by) == {"tunnel_skill_critic_refobs", *wanted} and {r.variant.task for r in runs} == {"curvy_tunnel"}
    assert all(r.dir.parent.name == "curvy_tunnel" for r in runs)
    src, warm = by["tunnel_skill_critic_refobs"], by["tunnel_skill_critic_refobs_w1m"]
    assert src.to_fork_point and src.stop_step == 500_000 and src.source is None
    assert warm.source is src and warm.first_step == 500_000 and warm.warmup_steps == 1_000_000
    for name in ("tunnel_spirl_refobs_w1m", "tunnel_reskill_refobs_w1m", "tunnel_skill_critic_refobs_w1m_qa_indep"):
        assert by[name].source is warm and by[name].first_step == 1_000_000 and by[name].stop_step == 2_000_000
        assert by[name].fork_point == warm.dir / experiments.WARMUP_CHECKPOINT_NAME
    for name in ("tunnel_sac_2m", "tunnel_bc_sac_2m"):
        assert by[name].source is None and by[name].steps_to_run() == 2_000_000
    cmd = " ".join(by["tunnel_reskill_refobs_w1m"].command())
    assert "params/tasks/curvy_tunnel.yaml" in cmd and "task=curvy_tunnel" in cmd and "algo=reskill" in cmd
    assert "qa_target=independent" in " ".join(by["tunnel_skill_critic_refobs_w1m_qa_indep"].command())
    lines = experiments.status_table(runs).splitlines()  # names longer than 36 characters keep the columns
    assert max(len(r.name) for r in runs) > 36 and len({ln.index(" todo ") for ln in lines[1:]}) == 1
    assert lines[0].index("state") == lines[1].index("todo")


def test_a_source_asked_for_only_through_its_fork_stops_at_the_fork_point_and_continues_later(tiny):
    """``--variants FORK``: the source runs to its warm-up checkpoint and no further (no done.json, so it is
    unfinished), a second invocation does not run it again, and asking for the source itself continues it
    to the budget's end: then it is the run made in one go (the fixture's skill_critic, same seed)."""
    variants = [{"name": "sc_src", "task": "diagonal_maze", "algo": "skill_critic",
                 "set": {"warmup_checkpoint": True}},
                {"name": "sp_fork", "task": "diagonal_maze", "algo": "spirl", "fork_from": "sc_src"}]
    f = tiny["tmp"] / "tiny_forkpoint.yaml"
    f.write_text(yaml.safe_dump(dict(TINY, name="tinyforkpoint", variants=variants)))
    exp = experiments.load_experiment(str(f))
    _, runs = experiments.plan_runs(exp, exp.budget("tiny"), tiny["root"], variants=["sp_fork"])
    src, fork = runs
    assert src.to_fork_point and not fork.to_fork_point and src.stop_step == 100 and fork.stop_step == 300
    assert "total_steps=100" in " ".join(src.command()) and "total_steps=300" in " ".join(fork.command())
    short = experiments.plan_runs(exp, exp.budget("tiny"), tiny["root"], variants=["sp_fork"],
                                  extra={"total_steps": 60})[1][0]
    assert short.to_fork_point and short.stop_step == 60  # never past the source's own total_steps
    argv = ["run", str(f), *tiny["base"], "--workers", "2"]
    assert experiments.main([*argv, "--variants", "sp_fork"]) == 0
    assert experiments.checkpoint_steps(src.dir / "checkpoint.pt") == 100 and src.warmup_checkpoint.is_file()
    assert last_step(src.dir) == 100 and not (src.dir / "done.json").exists() and src.done() is None
    assert src.reached() and (fork.dir / "done.json").is_file() and last_step(fork.dir) == 300
    assert "forkpoint" in experiments.status_table(runs)
    assert experiments.main([*argv, "--variants", "sp_fork"]) == 0  # nothing left to run
    assert len(attempts(src.dir)) == 1 and len(attempts(fork.dir)) == 1
    # the source asked for itself: continued from its fork point to the end, the straight run bit for bit
    assert experiments.main([*argv, "--variants", "sc_src"]) == 0
    assert [a["start"] for a in attempts(src.dir)] == [0, 100] and (src.dir / "done.json").is_file()

    def rows(run_dir):  # less the evaluation each attempt ends with (at 100 here, at 200 in the fixture's run)
        return [r for r in metric_rows(run_dir)
                if not (r["step"] in ("100", "200") and all(k.startswith("eval/") for k in r if k != "step"))]
    assert rows(src.dir) == rows(tiny["runs"]["skill_critic"]) and any("ll/q" in r for r in rows(src.dir))
    # a source whose checkpoint went past its warm-up without keeping the fork point cannot give one
    lost = experiments.plan_runs(exp, exp.budget("tiny"), tiny["root"] / "lost", variants=["sp_fork"])[1][0]
    lost.dir.mkdir(parents=True)
    shutil.copyfile(src.dir / "checkpoint.pt", lost.dir / "checkpoint.pt")
    out = experiments.execute(lost, threading.Event(), {})
    assert out.status == "failed" and "fork point is lost" in out.detail


def test_a_fork_that_extends_the_warm_up_is_a_source_for_its_own_forks(tiny):
    """The paper's 1M + 1M on a 500k warm-up already run: a skill_critic fork with a longer hl_warmup_steps
    continues its source's warm-up (train_main --fork-from) and is exactly the run with that warm-up from
    step 0; SPiRL forks from its warm-up checkpoint in turn (a fork of a fork)."""
    longer = {"hl_warmup_steps": 200, "warmup_checkpoint": True}
    variants = [
        {"name": "sc_src", "task": "diagonal_maze", "algo": "skill_critic", "set": {"warmup_checkpoint": True}},
        {"name": "sc_ext", "task": "diagonal_maze", "algo": "skill_critic", "fork_from": "sc_src", "set": longer},
        {"name": "sp_ext", "task": "diagonal_maze", "algo": "spirl", "fork_from": "sc_ext",
         "set": {"hl_warmup_steps": 200}},
        {"name": "sc_200", "task": "diagonal_maze", "algo": "skill_critic", "set": longer},  # from step 0
        {"name": "sp", "task": "diagonal_maze", "algo": "spirl"},
    ]
    f = tiny["tmp"] / "tiny_extend.yaml"
    f.write_text(yaml.safe_dump(dict(TINY, name="tinyextend", variants=variants)))
    exp = experiments.load_experiment(str(f))
    _, runs = experiments.plan_runs(exp, exp.budget("tiny"), tiny["root"], variants=["sp_ext"])
    assert [r.variant.name for r in runs] == ["sc_src", "sc_ext", "sp_ext"]  # both sources planned, in order
    # sources not asked for run to their fork points only: sc_src to 100, sc_ext's warm-up to 200
    assert [(r.first_step, r.steps_to_run()) for r in runs] == [(0, 100), (100, 100), (200, 100)]
    assert [r.to_fork_point for r in runs] == [True, True, False]
    assert runs[2].command()[-1] == str(runs[1].dir / "checkpoint_warmup.pt")
    assert experiments.main(["run", str(f), *tiny["base"], "--workers", "2",
                             "--variants", "sc_src", "sc_ext", "sp_ext", "sc_200", "sp"]) == 0
    exp_dir = runs[0].dir.parent

    def rows(name, after=-1):
        return metric_rows(exp_dir / f"{name}_s0", after)
    assert rows("sc_ext") == rows("sc_200") and any("ll/q" in r for r in rows("sc_ext"))
    assert rows("sp_ext", 200) == rows("sp", 200) and rows("sp", 200)
    assert "warm-up extended to 200" in (exp_dir / "sc_ext_s0" / "train.log").read_text()
    # a fork that does not extend the warm-up writes no warm-up checkpoint: no fork may wait for one
    variants[1]["set"] = {"warmup_checkpoint": True}
    f.write_text(yaml.safe_dump(dict(TINY, variants=variants)))
    exp = experiments.load_experiment(str(f))
    with pytest.raises(experiments.DefinitionError, match="never writes a warm-up checkpoint"):
        experiments.plan_runs(exp, exp.budget("tiny"), tiny["root"], variants=["sp_ext"])
    variants[0]["fork_from"] = "sc_ext"
    f.write_text(yaml.safe_dump(dict(TINY, variants=variants)))
    with pytest.raises(experiments.DefinitionError, match="cycle"):
        experiments.load_experiment(str(f))


def test_critic_check_compares_q_with_the_returns_that_followed(tiny, capsys):
    from benchmarks import critic_check

    obs = np.array([[0.0], [1.0], [2.0], [5.0], [6.0]])
    nxt = np.array([[1.0], [2.0], [3.0], [6.0], [7.0]])  # rows 0-2 one episode, rows 3-4 the next
    ends = critic_check.episode_ends(obs, nxt)
    assert ends.tolist() == [False, False, True, False, True]
    g = critic_check.returns_within_episode(np.array([1.0, 0.0, 2.0, 0.0, 4.0]), ends, 0.5)
    assert g.tolist() == pytest.approx([1 + 0.25 * 2, 1.0, 2.0, 2.0, 4.0])
    # the route: the newest episodes with a reward, each from its start to its first rewarded row
    reward = np.array([0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 2.0, 0.0])
    ends = np.array([False, False, True, False, True, False, False, True])  # episodes 0-2, 3-4, 5-7
    rows, n = critic_check.route_rows(reward, ends, episodes=5)
    assert rows.tolist() == [0, 1, 5, 6] and n == 2
    rows, n = critic_check.route_rows(reward, ends, episodes=1)  # the newest only
    assert rows.tolist() == [5, 6] and n == 1
    rows, n = critic_check.route_rows(np.zeros(8), ends, episodes=5)
    assert len(rows) == 0 and n == 0
    with pytest.raises(ValueError, match="episodes must be >= 1"):
        critic_check.route_rows(reward, ends, episodes=0)
    run = tiny["runs"]["skill_critic"]
    r = critic_check.check_run(run, last=20, max_step_reward=1.0)  # 300 env steps: 30 skills
    assert r["algo"] == "skill_critic" and r["env_steps"] == 300 and r["last"] == 20 and r["n"] == 30
    assert r["bound"] == pytest.approx(10 / (1 - 0.99)) and np.isfinite(r["q"]) and r["g"] >= 0
    assert r["route_episodes"] == 0 and r["route_rows"] == 0  # 300 steps in a maze: no reward yet
    assert critic_check.main([str(run), "--last", "20"]) == 0
    out = capsys.readouterr().out
    assert f"| {run} | skill_critic | 0 | 300 |" in out and f"| {run} | 0 | 0 | - |" in out
    # the same run with a reward planted at its 5th skill: the route is skills 0-4 of the one episode
    import torch

    from skill_critic_ros.core.io import safe_torch_load
    from skill_critic_ros.core.runner import CHECKPOINT_NAME

    state = safe_torch_load(run / CHECKPOINT_NAME)
    state["learner"]["replay_hl"]["data"]["reward"][4] = 3.0
    planted = tiny["tmp"] / "planted.pt"
    torch.save(state, planted)
    r = critic_check.check_run(planted, last=20, max_step_reward=1.0, route_episodes=20)
    assert r["route_episodes"] == 1 and r["route_rows"] == 5
    assert r["g_route"] == pytest.approx(np.mean([3.0 * 0.99 ** (4 - i) for i in range(5)]), rel=1e-5)
    _, _, _, learner, rep = critic_check.open_run(planted)
    learner.load_state_dict(state["learner"])
    obs, z = rep["data"]["obs"][:5], rep["data"]["z"][:5]
    with torch.no_grad():
        q_taken = learner.hl.critic.min_q(obs, z)
        q_policy = learner.hl.critic.min_q(obs, learner.hl.policy.sample(obs, None, deterministic=True)[0])
    assert r["q_taken"] == pytest.approx(float(q_taken.mean()), rel=1e-5)
    assert r["q_policy"] == pytest.approx(float(q_policy.mean()), rel=1e-5)
    assert r["policy_preferred"] == pytest.approx(float((q_policy > q_taken).float().mean()))
    assert critic_check.main([str(planted), "--route-episodes", "1"]) == 0
    assert f"| {planted} | 1 | 5 |" in capsys.readouterr().out
    with pytest.raises(ValueError, match="no HL replay"):
        critic_check.check_run(tiny["runs"]["sac"], last=10, max_step_reward=1.0)


def test_critic_refit_runs_the_hl_update_on_a_runs_replay(tiny, capsys):
    from benchmarks import critic_refit

    run = tiny["runs"]["skill_critic"]
    rows = critic_refit.refit(run, updates=6, every=3, frozen_policy=False, write=lambda s: None)
    assert [r["updates"] for r in rows] == [3, 6] and all(np.isfinite(r["q"]) for r in rows)
    frozen = critic_refit.refit(run, updates=4, every=2, frozen_policy=True, write=lambda s: None)
    assert all(r["kl"] == pytest.approx(0.0, abs=1e-6) for r in frozen)  # the policy stays the prior
    assert all(r["alpha"] == pytest.approx(1.0) for r in frozen)  # alpha_z is not stepped either
    assert critic_refit.main([str(run), "--updates", "2", "--every", "1", "--set", "gamma_z=0.5"]) == 0
    out = capsys.readouterr().out
    assert "| 2 |" in out and "gamma_z=0.5" in out
    with pytest.raises(ValueError, match="unknown trainer parameters"):
        critic_refit.refit(run, 1, 1, False, write=lambda s: None, overrides={"bogus": 1})


def test_diagonal_share_separates_right_angles_from_diagonal_motion():
    t = np.linspace(0.0, 1.0, 101)[:, None]
    diagonal = np.hstack([t, t]) * 5.0  # 45 degrees: every window is diagonal
    assert report.diagonal_share(diagonal) == pytest.approx(1.0)
    # a right-angle staircase of 1 m steps at the same speed: only the windows across a corner can be diagonal
    legs = []
    for i in range(5):
        legs += [np.hstack([i + t, np.full_like(t, i)]), np.hstack([np.full_like(t, i + 1), i + t])]
    stairs = np.vstack(legs)
    assert report.diagonal_share(stairs) < 0.15
    # 20 degrees off an axis is nearer the axis; 30 degrees off it (15 off the diagonal) is diagonal
    a = np.radians(20.0)
    assert report.diagonal_share(np.hstack([np.cos(a) * t, np.sin(a) * t]) * 5) == 0.0
    a = np.radians(30.0)
    assert report.diagonal_share(np.hstack([np.cos(a) * t, np.sin(a) * t]) * 5) == pytest.approx(1.0)
    # standing still or too short: no heading at all
    assert np.isnan(report.diagonal_share(np.zeros((50, 2))))
    assert np.isnan(report.diagonal_share(diagonal[:5]))


def test_a_variant_has_one_colour_in_every_report():
    """Curves and trajectory plots colour a variant alike: the algorithms' fixed colours (SPiRL orange,
    Skill-Critic green), spare colours for other variant names, whatever the report's variant order."""
    groups = {("diagonal_maze", v, "in-process"): [] for v in ("spirl", "skill_critic", "sc_fork_x", "aaa")}
    groups[("curvy_tunnel", "zzz", "in-process")] = []
    colours = report.variant_colours(groups, "diagonal_maze")
    assert colours["spirl"] == "tab:orange" and colours["skill_critic"] == "tab:green"
    assert set(colours) == {"spirl", "skill_critic", "sc_fork_x", "aaa"}
    assert len(set(colours.values())) == 4 and colours["aaa"] in report.SPARE_COLOURS
    # a report of many forks (the LL ablations: seven variants, none named for its algorithm) gives each
    # its own colour; the spare colours ran out at six before, and the seventh repeated the first
    many = {("diagonal_maze", f"v{i:02d}", "in-process"): [] for i in range(len(report.SPARE_COLOURS) + 3)}
    many[("diagonal_maze", "spirl", "in-process")] = []
    colours = report.variant_colours(many, "diagonal_maze")
    assert colours["spirl"] == "tab:orange"
    assert len(set(colours.values())) == len(colours)
