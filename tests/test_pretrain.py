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

    data = _maze_dataset(tmp_path / "demos.h5")
    assert main(["--set", f"dataset={data}", "--set", f"output_dir={tmp_path / 'run'}", "--set", "epochs=1",
                 "--set", "steps_per_epoch=3", "--set", "batch_size=16", "--set", "progress=false"]) == 0
    capsys.readouterr()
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
