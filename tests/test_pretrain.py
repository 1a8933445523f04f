"""Stage 1 training loop and the `pretrain` executable (small synthetic data, a few hundred steps)."""
import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml

from _skill_data import as_dataset, synthetic_episodes, synthetic_spec
from sim_bridge.dataset import load_dataset, write_dataset
from sim_bridge.maze.env import ENV_VERSION, OBS_LABELS
from sim_bridge.registry import make_env
from skill_critic_ros import config
from skill_critic_ros.core.pretrain import SCHEMA, pretrain
from skill_critic_ros.core.skills import load_skill_checkpoint
from skill_critic_ros.pretrain_main import main

REPO = Path(__file__).resolve().parent.parent
TINY = {"H": 5, "nz": 4, "decoder_layers": 2, "decoder_units": 64, "prior_layers": 2, "prior_units": 64,
        "encoder_units": 32, "progress": False}


def test_training_lowers_validation_loss(tmp_path):
    ds = as_dataset(synthetic_episodes(30, seed=1))
    params = config.resolve("pretrain", SCHEMA, [], {
        **TINY, "epochs": 3, "steps_per_epoch": 100, "batch_size": 32, "lr": 3e-3,
        "output_dir": str(tmp_path / "run")})
    res = pretrain(params, dataset=ds, spec=synthetic_spec(), log=False)
    first, last = res.history[0], res.history[-1]
    assert len(res.step_losses) == 300 and last["step"] == 300
    assert last["val/rec"] < 0.5 * first["val/rec"], (first, last)
    assert last["val/vae"] < 0.5 * first["val/vae"], (first, last)
    # the learned prior fits the (detached) posteriors better than N(0, I) does
    assert last["val/prior"] < last["val/kl"], (first, last)
    # CSV: one row before training and one per epoch, with validation and training columns
    rows = list(csv.DictReader(open(tmp_path / "run" / "metrics.csv")))
    assert [int(float(r["epoch"])) for r in rows] == [0, 1, 2, 3]
    assert float(rows[-1]["val/rec"]) == pytest.approx(last["val/rec"])
    assert "train/total" in rows[-1] and "windows_per_s" in rows[-1]
    # the checkpoint is the last epoch's model and knows its split and data
    model, meta = load_skill_checkpoint(res.checkpoint, spec=synthetic_spec())
    assert meta["epoch"] == 3 and meta["dataset_fingerprint"] == "synthetic"
    assert set(meta["val_episodes"]).isdisjoint(meta["train_episodes"]) and len(meta["val_episodes"]) == 3
    for a, b in zip(model.state_dict().values(), res.model.state_dict().values()):
        assert torch.equal(a, b)


def _maze_dataset(path: Path) -> Path:
    """Synthetic episodes with the maze's observation layout, recorded as env 'random_maze'."""
    eps = synthetic_episodes(10, min_len=30, max_len=60, seed=2, obs_dim=len(OBS_LABELS))
    meta = {"env_name": "random_maze", "env_version": ENV_VERSION, "obs_labels": list(OBS_LABELS),
            "agent_centric": list(OBS_LABELS[2:]), "act_dim": 2, "planner": "synthetic test data", "seed": 2}
    return write_dataset(path, eps, meta)


def _tiny_checkpoint(tmp_path: Path, capsys) -> Path:
    """Pretrain 3 steps on _maze_dataset into tmp_path/run/skills.pt; returns the dataset's path."""
    data = _maze_dataset(tmp_path / "demos.h5")
    assert main(["--set", f"dataset={data}", "--set", f"output_dir={tmp_path / 'run'}", "--set", "epochs=1",
                 "--set", "steps_per_epoch=3", "--set", "batch_size=16", "--set", "progress=false"]) == 0
    capsys.readouterr()
    return data


def test_cli_with_params_file_and_set(tmp_path):
    data = _maze_dataset(tmp_path / "demos.h5")
    pfile = tmp_path / "task.yaml"
    pfile.write_text(yaml.safe_dump({
        "/**": {"ros__parameters": {"seed": 3, "some_other_nodes_param": 1}},
        "pretrain": {"ros__parameters": {**TINY, "dataset": str(data), "output_dir": str(tmp_path / "out"),
                                         "epochs": 5, "steps_per_epoch": 4, "batch_size": 16}},
    }))
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-m", "skill_critic_ros.pretrain_main", "--params-file", str(pfile),
                           "--set", "epochs=1"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120,
                          start_new_session=True)
    assert proc.returncode == 0, proc.stderr
    assert "1 epochs" in proc.stdout and "windows/s" in proc.stdout
    model, meta = load_skill_checkpoint(tmp_path / "out" / "skills.pt", spec=make_env("random_maze").spec)
    assert meta["params"]["epochs"] == 1  # --set wins over the file
    assert meta["params"]["H"] == 5 and meta["params"]["seed"] == 3  # from the file (node and /** sections)
    assert meta["dataset_fingerprint"] == load_dataset(data).fingerprint()
    assert meta["step"] == 4
    # ROS spelling, in-process; the checkpoint also loads for another maze (same observation layout)
    rc = main(["--ros-args", "--params-file", str(pfile), "-p", "epochs:=2", "-p", f"output_dir:={tmp_path / 'ros'}"])
    assert rc == 0
    _, meta = load_skill_checkpoint(tmp_path / "ros" / "skills.pt", spec=make_env("diagonal_maze").spec)
    assert meta["epoch"] == 2


@pytest.mark.parametrize("args, words", [
    (["--set", "lr=-1"], ["pretrain.lr", "-1", "[1e-07, 1.0]"]),
    (["--set", "epochs=abc"], ["pretrain.epochs", "expected int"]),
    (["--set", "learning_rate=0.1"], ["pretrain.learning_rate", "unknown"]),
    (["--set", "optimizer=sgd"], ["pretrain.optimizer", "'adam'"]),
    (["-p", "H:=0", "--ros-args"], ["unexpected arguments"]),
    (["--set", "dataset=/nonexistent/demos.h5"], ["pretrain.dataset", "not found"]),
])
def test_bad_parameter_fails_naming_it(args, words, capsys, tmp_path):
    rc = main(args + ["--set", f"output_dir={tmp_path}"])
    err = capsys.readouterr().err
    assert rc == 2
    for w in words:
        assert w in err, err


def test_help_lists_every_parameter(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for p in SCHEMA:
        assert p.name in out


def test_eval_skills_command(tmp_path, capsys):
    """Reconstruction + prior/unit/random rollouts in unseen mazes + PNG, on a tiny checkpoint."""
    import json

    from skill_critic_ros.tools.eval_skills import main as eval_main

    data = _tiny_checkpoint(tmp_path, capsys)
    rc = eval_main(["--checkpoint", str(tmp_path / "run" / "skills.pt"), "--episodes", "2", "--episode-steps", "30",
                    "--out", str(tmp_path / "eval"), "--set", "plot_episodes=1"])
    out = capsys.readouterr().out
    assert rc == 0, out
    for word in ("prior", "unit", "random", "cells/episode", "wall contact", "posterior mean"):
        assert word in out
    report = json.load(open(tmp_path / "eval" / "eval.json"))
    assert set(report["rollouts"]) == {"prior", "unit", "random"}
    for s in report["rollouts"].values():
        assert len(s["cells_per_episode"]) == 2 and all(c >= 1 for c in s["cells_per_episode"])
        assert 0.0 <= s["contact_fraction"] <= 1.0
    # evaluation mazes are not the dataset's
    assert not set(report["layout_seeds"]) & set(load_dataset(data).layout_seeds.tolist())
    assert report["reconstruction"]["episodes"].startswith("validation episodes")
    assert (tmp_path / "eval" / "trajectories_0.png").stat().st_size > 1000
    # a missing checkpoint is a clear error, not a traceback
    assert eval_main(["--checkpoint", str(tmp_path / "nope.pt")]) == 2
    assert "checkpoint not found" in capsys.readouterr().err


ROOM = """\
; a small open room: the goal cell is next to the start cell (1 m, the goal radius)
######
#SG..#
#....#
######
"""


def test_eval_skills_task_rollouts_start_at_the_task_start_and_count_the_goal(tmp_path, capsys):
    """--task: every episode starts at the task's start; the goal metrics agree with the recorded paths."""
    import json

    import numpy as np

    from skill_critic_ros.tools.eval_skills import main as eval_main
    from skill_critic_ros.tools.eval_skills import rollouts, task_episodes

    data = _tiny_checkpoint(tmp_path, capsys)
    room = tmp_path / "room.txt"
    room.write_text(ROOM)
    model, _ = load_skill_checkpoint(tmp_path / "run" / "skills.pt")
    env = make_env(str(room))
    start, goal, radius, noise = env.layout.cell_to_xy(env.layout.start), env.goal_xy, env.goal_radius, env.start_noise
    env.close()
    reached_any = 0
    for policy in ("prior", "unit", "random"):
        stats = rollouts(policy, model, task_episodes(str(room), 4, 150, seed=7), 150, seed=7, contact_margin=0.02)
        again = rollouts(policy, model, task_episodes(str(room), 4, 150, seed=7), 150, seed=7, contact_margin=0.02)
        assert len(stats) == 4
        for s, t in zip(stats, again):  # seeded: the same episodes twice
            assert np.array_equal(s.path, t.path) and s.ret == t.ret
        starts = np.stack([s.path[0] for s in stats])
        assert np.all(np.abs(starts - start) <= noise + 1e-6), starts
        assert len({tuple(p) for p in starts}) == 4  # one env seed per episode: different start noise
        for s in stats:
            dist = np.hypot(*(s.path.astype(float) - goal).T)
            at_goal = np.flatnonzero(dist[1:] <= radius)  # path[0] is the reset, before step 0
            assert s.min_goal_distance == pytest.approx(dist.min(), abs=1e-4)
            assert s.ret == len(at_goal)  # sparse reward: +1 per step ending within the radius
            assert s.reached_goal == (len(at_goal) > 0)
            assert s.first_goal_step == (int(at_goal[0]) if len(at_goal) else -1)
            reached_any += s.reached_goal
    assert reached_any > 0  # the goal branch was exercised
    rc = eval_main(["--checkpoint", str(tmp_path / "run" / "skills.pt"), "--episodes", "3", "--episode-steps",
                    "150", "--task", str(room), "--out", str(tmp_path / "eval"), "--set", "plot_episodes=2"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert f"3 episodes of {room} from its start" in out and "closest" in out
    report = json.load(open(tmp_path / "eval" / "eval.json"))
    assert report["task"] == str(room) and report["episode_seeds"] == [12345, 12346, 12347]
    for s in report["rollouts"].values():
        assert s["episodes_at_goal"] == sum(f >= 0 for f in s["first_goal_step_per_episode"])
        assert s["goal_reached"] == pytest.approx(s["episodes_at_goal"] / 3)
        share = np.array(s["visit_share"])
        assert share.shape == (4, 6) and share[1, 1] == pytest.approx(1.0)  # every episode starts in S
        assert share[0].sum() == 0 and share[:, 0].sum() == 0  # walls are never entered
        assert share.max() <= 1.0 + 1e-9 and share.sum() > 1.0  # episodes move on from the start cell
        # grid steps from the goal cell (1, 2): start cell 1, the goal cell 0 once entered
        steps = s["closest_route_steps_per_episode"]
        assert all(0 <= x <= 1 for x in steps) and (min(steps) == 0) == (share[1, 2] > 0)
    for name in ("trajectories_prior.png", "trajectories_unit.png", "trajectories_random.png", "visits.png",
                 "progress.png"):
        assert (tmp_path / "eval" / name).stat().st_size > 1000
    # rollouts only: with a task the dataset is not needed; without one it is (the layouts to avoid)
    data.unlink()
    rc = eval_main(["--checkpoint", str(tmp_path / "run" / "skills.pt"), "--episodes", "1", "--episode-steps",
                    "20", "--task", str(room), "--out", str(tmp_path / "eval2"), "--set", "reconstruction=false"])
    assert rc == 0 and "not evaluated" in capsys.readouterr().out
    assert json.load(open(tmp_path / "eval2" / "eval.json"))["reconstruction"] is None
    assert eval_main(["--checkpoint", str(tmp_path / "run" / "skills.pt"), "--set", "reconstruction=false"]) == 2
    assert "eval_skills.dataset" in capsys.readouterr().err
    # an unknown task is a parameter error naming it, before any rollout
    assert eval_main(["--checkpoint", str(tmp_path / "run" / "skills.pt"), "--task", "no_such_task"]) == 2
    assert "eval_skills.task" in capsys.readouterr().err
    assert eval_main(["--checkpoint", str(tmp_path / "run" / "skills.pt"), "--task", "random_maze"]) == 2
    assert "one maze layout" in capsys.readouterr().err
