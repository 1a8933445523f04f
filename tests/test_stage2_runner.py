"""In-process runner: end-to-end training, logging, checkpoints and exact resume; the train_main CLI."""
import csv
import dataclasses

import numpy as np
import pytest
import torch

from skill_critic_ros.core.algo import Agent
from skill_critic_ros.core.io import CheckpointError, CheckpointMismatchError, safe_torch_load
from skill_critic_ros.core.runner import run_training
from skill_critic_ros.core.skills import save_skill_checkpoint
from stage2_helpers import ToyPointEnv, assert_same_state, tiny_cfg, tiny_skill_model

H = 4


def _run(cfg, sm, quiet=True, eval_env=None):
    return run_training(cfg, env=ToyPointEnv(30), eval_env=eval_env or ToyPointEnv(30), skill_model=sm,
                        write=(lambda s: None) if quiet else print)


class DistanceToyEnv(ToyPointEnv):
    """ToyPointEnv rewarded by minus the distance to the goal: an evaluation that any change of policy moves."""

    def step(self, action):
        obs, _, terminated, truncated, info = super().step(action)
        return obs, -float(np.linalg.norm(self._pos - self._goal)), terminated, truncated, info


@pytest.mark.parametrize("algo", ["skill_critic", "reskill", "sac"])
def test_resume_is_exact(tmp_path, algo):
    """Train N steps in one go vs N/2 + resume + N/2 (mid-episode, mid-skill): identical state."""
    sm = tiny_skill_model(ToyPointEnv().spec, H=H) if algo != "sac" else None
    common = dict(hl_warmup_steps=40, learning_starts=8, eval_interval=50, log_interval=10)
    full = _run(tiny_cfg(algo, total_steps=110, run_dir=str(tmp_path / "full"), **common), sm)
    _run(tiny_cfg(algo, total_steps=55, run_dir=str(tmp_path / "split"), **common), sm)  # 55 % 30, 55 % 4 != 0
    split = _run(tiny_cfg(algo, total_steps=110, run_dir=str(tmp_path / "split"), resume=True, **common), sm)
    assert full["env_steps"] == split["env_steps"] == 110 and full["updates"] == split["updates"] > 0
    sa, sb = full["learner"].state_dict(), split["learner"].state_dict()
    assert sa.pop("config")["run_dir"] != sb.pop("config")["run_dir"]  # only paths and 'resume' differ
    assert_same_state(sa, sb)
    a = safe_torch_load(tmp_path / "full" / "checkpoint.pt")
    b = safe_torch_load(tmp_path / "split" / "checkpoint.pt")
    for s in (a, b):
        del s["learner"]["config"]
    assert_same_state({k: a[k] for k in ("learner", "assembler", "collector")},
                      {k: b[k] for k in ("learner", "assembler", "collector")})


def test_training_writes_metrics_and_a_checkpoint(tmp_path):
    sm = tiny_skill_model(ToyPointEnv().spec, H=H)
    cfg = tiny_cfg("skill_critic", total_steps=120, hl_warmup_steps=40, eval_interval=60, log_interval=20,
                   checkpoint_interval=60, run_dir=str(tmp_path / "run"))
    lines = []
    summary = run_training(cfg, env=ToyPointEnv(30), eval_env=ToyPointEnv(30), skill_model=sm, write=lines.append)
    assert {"eval/return", "eval/success", "eval/time_to_goal"} <= set(summary)
    with open(tmp_path / "run" / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    cols = set(rows[0])
    for name in ("episode/return", "episode/success", "eval/return", "eval/success", "eval/time_to_goal",
                 "hl/alpha", "ll/alpha", "hl/kl", "ll/kl", "hl/q", "ll/q", "rate/env_steps_per_s",
                 "rate/updates_per_s"):
        assert name in cols, name
    assert [r["step"] for r in rows if r.get("episode/return")] == ["30", "60", "90", "120"]
    assert sum(1 for r in rows if r.get("eval/return")) == 2  # steps 60 and 120
    state = safe_torch_load(tmp_path / "run" / "checkpoint.pt")
    assert state["env_steps"] == 120 and state["learner"]["replay_ll"]["size"] == 120
    assert any("done" in line for line in lines) and any("starting" in line for line in lines)


def test_resume_refuses_another_configuration_or_environment(tmp_path):
    sm = tiny_skill_model(ToyPointEnv().spec, H=H)
    base = dict(total_steps=50, run_dir=str(tmp_path / "r"), hl_warmup_steps=20)
    _run(tiny_cfg("skill_critic", **base), sm)
    with pytest.raises(CheckpointMismatchError, match="delta_a"):
        _run(tiny_cfg("skill_critic", **dict(base, total_steps=80, resume=True, delta_a=9.0)), sm)

    class OtherDynamics(ToyPointEnv):
        def step(self, action):
            return super().step(np.asarray(action) * 0.5)

    with pytest.raises(CheckpointError, match="re-simulating"):
        run_training(tiny_cfg("skill_critic", **dict(base, total_steps=80, resume=True)), env=OtherDynamics(30),
                     eval_env=ToyPointEnv(30), skill_model=sm, write=lambda s: None)


def _maze_task_args(tmp_path, total_steps: int) -> list[str]:
    """train_main arguments for a tiny Skill-Critic run on diagonal_maze (a tiny skill checkpoint, small
    nets and batches, 30-step episodes); callers add run_dir and their own settings."""
    from sim_bridge.registry import make_env

    spec = make_env("diagonal_maze").spec
    ckpt = tmp_path / "skills.pt"
    save_skill_checkpoint(ckpt, tiny_skill_model(spec, H=H), {"env_spec": spec.to_dict()})
    return ["--params-file", "params/tasks/diagonal_maze.yaml", "--set", f"skill_checkpoint={ckpt}",
            "--set", f"total_steps={total_steps}", "--set", "max_episode_steps=30", "--set", "hl_warmup_steps=20",
            "--set", "learning_starts=10", "--set", "batch_size_hl=8", "--set", "batch_size_ll=8",
            "--set", "critic_hidden=[16, 16]", "--set", "eval_episodes=1", "--set", "tensorboard=false",
            "--set", "progress_interval_s=0"]


def test_train_main_runs_a_maze_task_from_the_yaml(tmp_path, capsys):
    from skill_critic_ros.train_main import main

    args = _maze_task_args(tmp_path, total_steps=60) + ["--set", f"run_dir={tmp_path}/{{algo}}"]
    assert main(args) == 0
    assert (tmp_path / "skill_critic" / "checkpoint.pt").is_file()
    assert "env_steps=60" in capsys.readouterr().out
    assert main(args + ["--set", "qa_target=bogus"]) == 2
    assert "trainer.qa_target" in capsys.readouterr().err


def test_train_main_stops_on_sigint_even_when_started_with_sigint_ignored(tmp_path):
    """A background job of a non-interactive shell inherits SIGINT ignored; train_main still stops on it."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    cmd = [sys.executable, "-m", "skill_critic_ros.train_main", *_maze_task_args(tmp_path, total_steps=10_000_000),
           "--set", f"run_dir={tmp_path}/run"]
    proc = subprocess.Popen(cmd, cwd=Path(__file__).resolve().parents[1], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        deadline = time.monotonic() + 120
        for line in proc.stdout:  # training has started once the runner says so
            if "starting" in line or time.monotonic() > deadline:
                break
        os.kill(proc.pid, signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, out
    assert "interrupted" in out


def test_config_rejects_bad_hidden_sizes():
    with pytest.raises(ValueError, match="trainer.critic_hidden"):
        dataclasses.replace(tiny_cfg(), critic_hidden=[0])


def test_bc_sac_clones_the_demonstrations_file_before_sac(tmp_path):
    from sim_bridge.dataset import write_dataset
    from stage2_helpers import OBS_LABELS

    g = np.random.default_rng(0)
    episodes = []
    for i in range(3):
        obs = g.uniform(-1, 1, (40, 6)).astype(np.float32)
        episodes.append({"observations": obs, "actions": np.tanh(obs[:, 4:6]), "rewards": np.zeros(40),
                         "terminals": np.zeros(40, bool), "timeouts": np.eye(1, 40, 39, dtype=bool)[0],
                         "layout_seed": i, "success": False})
    meta = {"env_name": "toy_point", "env_version": "1", "obs_labels": list(OBS_LABELS), "agent_centric": [],
            "act_dim": 2, "planner": "test", "seed": 0}
    write_dataset(tmp_path / "demos.h5", episodes, meta)
    cfg = tiny_cfg("bc_sac", total_steps=20, learning_starts=1000, bc_steps=400, lr_actor=3e-3,
                   dataset=str(tmp_path / "demos.h5"), run_dir=str(tmp_path / "run"))
    untrained = Agent.build(cfg, ToyPointEnv().spec)
    learner = _run(cfg, None)["learner"]
    assert learner.bc_done
    obs, demo = torch.from_numpy(episodes[0]["observations"]), torch.from_numpy(episodes[0]["actions"])
    with torch.no_grad():
        err_before = torch.mean((torch.tanh(untrained.flat(obs)[0]) - demo) ** 2)
        err_after = torch.mean((torch.tanh(learner.agent.flat(obs)[0]) - demo) ** 2)
    assert err_after < 0.25 * err_before, (err_before, err_after)
    with open(tmp_path / "run" / "metrics.csv") as f:
        assert any(r.get("bc/loss") for r in csv.DictReader(f))
    meta["obs_labels"] = [f"x{i}" for i in range(6)]
    write_dataset(tmp_path / "other.h5", episodes, meta)
    with pytest.raises(CheckpointMismatchError, match="demonstrations"):
        _run(dataclasses.replace(cfg, dataset=str(tmp_path / "other.h5"), run_dir=str(tmp_path / "run2")), None)


def test_acting_policies_change_only_at_sync_points(tmp_path):
    sm = tiny_skill_model(ToyPointEnv().spec, H=H)
    common = dict(policy_sync_interval=50, hl_warmup_steps=1000, learning_starts=8, eval_interval=0,
                  eval_episodes=0)
    initial = Agent.build(tiny_cfg("skill_critic", **common), ToyPointEnv().spec, sm).hl_state_dict()
    for steps, synced in ((49, False), (50, True)):
        cfg = tiny_cfg("skill_critic", total_steps=steps, run_dir=str(tmp_path / str(steps)), **common)
        learned = _run(cfg, sm)["learner"].agent.hl_state_dict()
        acting = safe_torch_load(tmp_path / str(steps) / "checkpoint.pt")["acting_agent"]["hl"]
        assert not all(torch.equal(learned[k], initial[k]) for k in initial)  # the HL has trained
        assert_same_state(acting, learned if synced else initial)


def test_a_fork_at_the_warmup_checkpoint_continues_its_source_bit_for_bit(tmp_path):
    """warmup_checkpoint keeps the state at the end of the HL warm-up; a fork there with the source's own
    configuration is the source itself (the LL learner, rebuilt from the same seed, was untouched)."""
    from skill_critic_ros.core.runner import WARMUP_CHECKPOINT_NAME, fork_state

    sm = tiny_skill_model(ToyPointEnv().spec, H=H)
    common = dict(hl_warmup_steps=40, learning_starts=8, eval_interval=50, log_interval=10, total_steps=110)
    src = _run(tiny_cfg("skill_critic", run_dir=str(tmp_path / "src"), warmup_checkpoint=True, **common), sm)
    warm = safe_torch_load(tmp_path / "src" / WARMUP_CHECKPOINT_NAME)
    assert warm["env_steps"] == 40 and warm["learner"]["ll"]["updates"] == 0 and warm["learner"]["hl"]["updates"] > 0
    cfg = tiny_cfg("skill_critic", run_dir=str(tmp_path / "fork"), resume=True, **common)
    (tmp_path / "fork").mkdir()
    torch.save(fork_state(warm, cfg, ToyPointEnv().spec, sm), tmp_path / "fork" / "checkpoint.pt")
    fork = _run(cfg, sm)
    a, b = src["learner"].state_dict(), fork["learner"].state_dict()
    ca, cb = a.pop("config"), b.pop("config")
    assert {k for k in ca if ca[k] != cb[k]} == {"run_dir", "resume", "warmup_checkpoint"}
    assert_same_state(a, b)
    # other algorithms and runs without the flag keep no warm-up checkpoint
    _run(tiny_cfg("skill_critic", run_dir=str(tmp_path / "plain"), **common), sm)
    _run(tiny_cfg("reskill", run_dir=str(tmp_path / "reskill"), warmup_checkpoint=True, **common), sm)
    assert not (tmp_path / "plain" / WARMUP_CHECKPOINT_NAME).exists()
    assert not (tmp_path / "reskill" / WARMUP_CHECKPOINT_NAME).exists()


def test_a_fork_rebuilds_the_ll_from_its_configuration_and_refuses_other_changes(tmp_path):
    from skill_critic_ros.core.runner import WARMUP_CHECKPOINT_NAME, fork_state

    spec = ToyPointEnv().spec
    sm = tiny_skill_model(spec, H=H)
    common = dict(hl_warmup_steps=40, learning_starts=8, eval_interval=50, log_interval=10, total_steps=60)
    _run(tiny_cfg("skill_critic", run_dir=str(tmp_path / "src"), warmup_checkpoint=True, **common), sm)
    warm = safe_torch_load(tmp_path / "src" / WARMUP_CHECKPOINT_NAME)
    cfg = tiny_cfg("skill_critic", run_dir=str(tmp_path / "fork"), resume=True, delta_a=1.0, log_sigma_a=-2.0,
                   ll_policy_delay_steps=10, **common)
    state = fork_state(warm, cfg, spec, sm)
    assert state["config"]["delta_a"] == 1.0 and state["learner"]["config"]["log_sigma_a"] == -2.0
    for agent in (state["learner"]["agent"], state["acting_agent"]):  # the LL policy: log std = new sigma_a
        assert torch.all(agent["ll"]["ll.log_std_head.bias"] == -2.0) and bool(agent["ll"]["ll_finetune"])
    assert torch.all(warm["learner"]["agent"]["ll"]["ll.log_std_head.bias"] == -3.0)
    assert_same_state(state["learner"]["hl"], warm["learner"]["hl"])
    assert_same_state(state["learner"]["replay_ll"], warm["learner"]["replay_ll"])
    (tmp_path / "fork").mkdir()
    torch.save(state, tmp_path / "fork" / "checkpoint.pt")
    out = _run(cfg, sm)
    assert out["learner"].ll.delta_a == 1.0 and out["env_steps"] == 60 and out["learner"].ll.updates > 0
    with pytest.raises(CheckpointMismatchError, match="gamma_z"):  # acts during the warm-up: not forkable
        fork_state(warm, tiny_cfg("skill_critic", gamma_z=0.9, **common), spec, sm)
    with pytest.raises(CheckpointMismatchError, match="only skill_critic"):
        fork_state(warm, tiny_cfg("sac", **common), spec, sm)
    late = safe_torch_load(tmp_path / "src" / "checkpoint.pt")  # step 60: past the warm-up
    with pytest.raises(CheckpointMismatchError, match="end of the HL warm-up"):
        fork_state(late, tiny_cfg("skill_critic", **common), spec, sm)


def _assert_fork_is_the_run_from_scratch(tmp_path, scratch, fork, changed, fork_step):
    """The runs in tmp_path/scratch and tmp_path/fork end the same: learner (configs differing in
    ``changed`` only), acting policies, assembler, collector, and every metrics row after ``fork_step``."""
    a, b = scratch["learner"].state_dict(), fork["learner"].state_dict()
    ca, cb = a.pop("config"), b.pop("config")
    assert {k for k in ca if ca[k] != cb[k]} == changed
    assert_same_state(a, b)
    end = [safe_torch_load(tmp_path / d / "checkpoint.pt") for d in ("scratch", "fork")]
    for key in ("acting_agent", "assembler", "collector"):
        assert_same_state(end[0][key], end[1][key], key)

    def rows(run):  # the fork's own rows: every value the same as the run from scratch
        with open(tmp_path / run / "metrics.csv") as f:
            return [{k: v for k, v in r.items() if not k.startswith(("wall", "rate/"))}
                    for r in csv.DictReader(f) if int(float(r["step"])) > fork_step]
    assert rows("scratch") == rows("fork") and rows("fork")


def test_a_spirl_fork_of_a_skill_critic_warmup_is_a_spirl_run_from_scratch(tmp_path):
    """Skill-Critic's warm-up is SPiRL's bit for bit, so SPiRL continuing it (experiment "paired") must
    end exactly where a SPiRL run from step 0 ends: learner, acting policies, episode, metrics."""
    from skill_critic_ros.core.runner import WARMUP_CHECKPOINT_NAME, fork_state

    spec = ToyPointEnv().spec
    sm = tiny_skill_model(spec, H=H)
    common = dict(hl_warmup_steps=40, policy_sync_interval=20, learning_starts=8, eval_interval=50,
                  log_interval=10, total_steps=110)
    _run(tiny_cfg("skill_critic", run_dir=str(tmp_path / "src"), warmup_checkpoint=True, **common), sm)
    scratch = _run(tiny_cfg("spirl", run_dir=str(tmp_path / "scratch"), **common), sm)
    warm = safe_torch_load(tmp_path / "src" / WARMUP_CHECKPOINT_NAME)
    cfg = tiny_cfg("spirl", run_dir=str(tmp_path / "fork"), resume=True, delta_a=1.0, **common)
    state = fork_state(warm, cfg, spec, sm)
    assert state["learner"]["algo"] == "spirl" and state["learner"]["replay_ll"] is None
    (tmp_path / "fork").mkdir()
    torch.save(state, tmp_path / "fork" / "checkpoint.pt")
    fork = _run(cfg, sm)
    assert fork["learner"].hl.updates > state["learner"]["hl"]["updates"] > 0  # it learnt after the fork
    _assert_fork_is_the_run_from_scratch(tmp_path, scratch, fork, {"run_dir", "resume", "delta_a"}, 40)
    # the HL side may not change, and the warm-up must end on a sync point of the acting policies
    with pytest.raises(CheckpointMismatchError, match="gamma_z"):
        fork_state(warm, tiny_cfg("spirl", **{**common, "gamma_z": 0.9}), spec, sm)
    odd = {**common, "policy_sync_interval": 30, "total_steps": 41}  # the warm-up ends between two syncs
    _run(tiny_cfg("skill_critic", run_dir=str(tmp_path / "odd"), warmup_checkpoint=True, **odd), sm)
    with pytest.raises(CheckpointMismatchError, match="sync point"):
        fork_state(safe_torch_load(tmp_path / "odd" / WARMUP_CHECKPOINT_NAME), tiny_cfg("spirl", **odd), spec, sm)
    late = safe_torch_load(tmp_path / "src" / "checkpoint.pt")
    with pytest.raises(CheckpointMismatchError, match="end of the HL warm-up"):
        fork_state(late, tiny_cfg("spirl", **common), spec, sm)
    with pytest.raises(CheckpointMismatchError, match="from a skill_critic warm-up"):
        fork_state(safe_torch_load(tmp_path / "scratch" / "checkpoint.pt"), cfg, spec, sm)


def test_a_reskill_fork_of_a_skill_critic_warmup_is_a_reskill_run_from_scratch(tmp_path):
    """ReSkill's warm-up is Skill-Critic's too (the HL alone, the residual off, the same LL transitions
    stored), so ReSkill continuing Skill-Critic's warm-up checkpoint must end exactly where a ReSkill run
    from step 0 ends, its residual trained after the fork: learner, acting policies, episode, metrics."""
    from skill_critic_ros.core.runner import WARMUP_CHECKPOINT_NAME, fork_state

    spec = ToyPointEnv().spec
    sm = tiny_skill_model(spec, H=H)
    common = dict(hl_warmup_steps=40, learning_starts=8, eval_interval=50, log_interval=10, total_steps=110,
                  reskill_residual_weight=0.5)
    _run(tiny_cfg("skill_critic", run_dir=str(tmp_path / "src"), warmup_checkpoint=True, **common), sm)
    scratch = _run(tiny_cfg("reskill", run_dir=str(tmp_path / "scratch"), **common), sm)
    warm = safe_torch_load(tmp_path / "src" / WARMUP_CHECKPOINT_NAME)
    cfg = tiny_cfg("reskill", run_dir=str(tmp_path / "fork"), resume=True, **common)
    state = fork_state(warm, cfg, spec, sm)
    assert state["learner"]["algo"] == "reskill" and state["learner"]["ll"]["updates"] == 0
    assert_same_state(state["learner"]["replay_ll"], warm["learner"]["replay_ll"])  # the warm-up's LL data kept
    init = {k: v for k, v in Agent.build(cfg, spec, sm).ll_state_dict().items() if k != "ll_finetune"}
    assert {k.split(".", 1)[0] for k in init} == {"decoder", "residual"}
    for agent in (state["learner"]["agent"], state["acting_agent"]):  # ReSkill's LL: decoder + fresh residual
        assert_same_state({k: v for k, v in agent["ll"].items() if k != "ll_finetune"}, init)
    (tmp_path / "fork").mkdir()
    torch.save(state, tmp_path / "fork" / "checkpoint.pt")
    fork = _run(cfg, sm)
    assert fork["learner"].ll.updates > 0 and fork["learner"].hl.updates > state["learner"]["hl"]["updates"]
    res = fork["learner"].agent.residual.net.mlp.last_layer.weight
    assert res.abs().sum() > 0  # the residual learnt after the fork (it starts at zero)
    _assert_fork_is_the_run_from_scratch(tmp_path, scratch, fork, {"run_dir", "resume"}, 40)
    # the HL side may not change; a residual weight may (it acts after the warm-up only)
    with pytest.raises(CheckpointMismatchError, match="gamma_z"):
        fork_state(warm, tiny_cfg("reskill", **{**common, "gamma_z": 0.9}), spec, sm)
    other = fork_state(warm, tiny_cfg("reskill", **{**common, "reskill_residual_weight": 0.2}), spec, sm)
    assert other["config"]["reskill_residual_weight"] == 0.2


def test_an_extended_warmup_is_the_run_with_the_longer_warmup_from_step_0(tmp_path):
    """A skill_critic fork with a longer hl_warmup_steps continues the source's warm-up (the LL stays at
    the decoder mean): learner, acting policies, episode, warm-up checkpoint and every metrics row, those
    of the source's warm-up end included, are those of a run that had the longer warm-up from step 0."""
    import shutil

    from skill_critic_ros.core.logger import MetricLogger
    from skill_critic_ros.core.runner import WARMUP_CHECKPOINT_NAME, fork_state, rewrite_warmup_end_rows

    spec = ToyPointEnv().spec
    sm = tiny_skill_model(spec, H=H)
    common = dict(policy_sync_interval=20, learning_starts=8, eval_interval=20, log_interval=10,
                  warmup_checkpoint=True, total_steps=110)
    _run(tiny_cfg("skill_critic", run_dir=str(tmp_path / "src"), hl_warmup_steps=40, **common), sm,
         eval_env=DistanceToyEnv(30))
    scratch = _run(tiny_cfg("skill_critic", run_dir=str(tmp_path / "scratch"), hl_warmup_steps=80, **common), sm,
                   eval_env=DistanceToyEnv(30))
    warm = safe_torch_load(tmp_path / "src" / WARMUP_CHECKPOINT_NAME)
    assert bool(warm["acting_agent"]["ll"]["ll_finetune"])  # the source's LL acts from step 40 on
    cfg = tiny_cfg("skill_critic", run_dir=str(tmp_path / "ext"), hl_warmup_steps=80, resume=True, **common)
    state = fork_state(warm, cfg, spec, sm)
    for agent in (state["learner"]["agent"], state["acting_agent"]):
        assert not bool(agent["ll"]["ll_finetune"])
    (tmp_path / "ext").mkdir()
    torch.save(state, tmp_path / "ext" / "checkpoint.pt")
    shutil.copyfile(tmp_path / "src" / "metrics.csv", tmp_path / "ext" / "metrics.csv")
    rewrite_warmup_end_rows(MetricLogger(tmp_path / "ext", tensorboard=False), state, cfg, sm, DistanceToyEnv(30))
    ext = _run(cfg, sm, eval_env=DistanceToyEnv(30))
    assert ext["learner"].ll.updates > 0  # the joint phase ran after the new warm-up end
    a, b = scratch["learner"].state_dict(), ext["learner"].state_dict()
    ca, cb = a.pop("config"), b.pop("config")
    assert {k for k in ca if ca[k] != cb[k]} == {"run_dir", "resume"}
    assert_same_state(a, b)
    for name in ("checkpoint.pt", WARMUP_CHECKPOINT_NAME):
        end = [safe_torch_load(tmp_path / d / name) for d in ("scratch", "ext")]
        assert end[0]["env_steps"] == end[1]["env_steps"] == (110 if name == "checkpoint.pt" else 80)
        for key in ("learner", "acting_agent", "assembler", "collector"):
            x, y = dict(end[0][key]), dict(end[1][key])
            x.pop("config", None), y.pop("config", None)
            assert_same_state(x, y, f"{name}: {key}")

    def rows(run):
        with open(tmp_path / run / "metrics.csv") as f:
            return [{k: v for k, v in r.items() if not k.startswith(("wall", "rate/"))} for r in csv.DictReader(f)]
    assert rows("scratch") == rows("ext")

    def eval_at(run, step):
        return [r["eval/return"] for r in rows(run) if r["step"] == step and r["eval/return"]]
    assert eval_at("src", "40") != eval_at("scratch", "40")  # the source evaluated its LL policy there
    assert eval_at("src", "20") == eval_at("scratch", "20")
    assert [r["schedule/warmup"] for r in rows("ext") if r["step"] == "40" and r["schedule/warmup"]] == ["1.0"]
    # only longer, and only from a warm-up that ended on a sync point of the acting policies
    with pytest.raises(CheckpointMismatchError, match="longer warm-up"):
        fork_state(warm, tiny_cfg("skill_critic", **{**common, "hl_warmup_steps": 20}), spec, sm)
    with pytest.raises(CheckpointMismatchError, match="hl_warmup_steps"):  # spirl continues it as it is
        fork_state(warm, tiny_cfg("spirl", **{**common, "hl_warmup_steps": 80}), spec, sm)
    odd = {**common, "policy_sync_interval": 30, "total_steps": 41}
    _run(tiny_cfg("skill_critic", run_dir=str(tmp_path / "odd"), hl_warmup_steps=40, **odd), sm)
    with pytest.raises(CheckpointMismatchError, match="extended warm-up needs .* sync point"):
        fork_state(safe_torch_load(tmp_path / "odd" / WARMUP_CHECKPOINT_NAME),
                   tiny_cfg("skill_critic", **{**odd, "hl_warmup_steps": 80}), spec, sm)


def test_train_main_fork_from_starts_at_the_source_then_resumes_its_own_checkpoint(tmp_path, capsys):
    import csv as _csv

    from skill_critic_ros.train_main import main

    args = _maze_task_args(tmp_path, total_steps=60) + [
        "--set", "policy_sync_interval=10", "--set", "log_interval=10", "--set", "resume=true"]
    assert main(args + ["--set", f"run_dir={tmp_path}/src", "--set", "warmup_checkpoint=true"]) == 0
    warm = tmp_path / "src" / "checkpoint_warmup.pt"
    fork_args = args + ["--set", f"run_dir={tmp_path}/fork", "--set", "delta_a=2.0", "--fork-from", str(warm)]
    capsys.readouterr()
    assert main(fork_args) == 0
    err = capsys.readouterr().err
    assert f"forked from {warm} at env step 20" in err and "resuming at step 20" in err
    with open(tmp_path / "fork" / "metrics.csv") as f:
        steps = [int(float(r["step"])) for r in _csv.DictReader(f)]
    assert steps[0] == 10 and steps[-1] == 60 and steps == sorted(steps)  # the source's warm-up rows, then its own
    assert safe_torch_load(tmp_path / "fork" / "checkpoint.pt")["config"]["delta_a"] == 2.0
    # invoked again: the run continues its own checkpoint (no new fork)
    assert main([*fork_args[:-2], "--set", "total_steps=70", *fork_args[-2:]]) == 0
    assert "forked" not in capsys.readouterr().err
    assert main(args + ["--set", f"run_dir={tmp_path}/bad", "--set", "gamma_z=0.5", "--fork-from", str(warm)]) == 2
    assert "gamma_z" in capsys.readouterr().err
    # --fork-allow: a diagnostic fork may change the named HL constants (SPiRL here, a looser delta_z)
    diag = args + ["--set", f"run_dir={tmp_path}/diag", "--set", "algo=spirl", "--set", "delta_z=10.0",
                   "--fork-from", str(warm)]
    assert main(diag) == 2 and "delta_z" in capsys.readouterr().err  # not without being asked
    assert main(diag + ["--fork-allow", "delta_z,lr_actor"]) == 2
    assert "not ['lr_actor']" in capsys.readouterr().err  # an optimiser's lr lives in its saved state
    assert main(diag + ["--fork-allow", "delta_z"]) == 0
    assert "forked from" in capsys.readouterr().err
    state = safe_torch_load(tmp_path / "diag" / "checkpoint.pt")
    assert state["config"]["delta_z"] == 10.0 and state["config"]["algo"] == "spirl" and state["env_steps"] == 60
    assert main(["--fork-allow", "delta_z"]) == 2  # needs --fork-from


def test_checkpoints_written_before_a_parameter_existed_still_resume(tmp_path):
    """A saved config without the ADDED_PARAMS means their neutral values: such runs resume, and their
    config loads (report.py rebuilds final policies from it)."""
    from skill_critic_ros.core.algo import ADDED_PARAMS, AlgoConfig

    sm = tiny_skill_model(ToyPointEnv().spec, H=H)
    base = dict(total_steps=50, run_dir=str(tmp_path / "r"), hl_warmup_steps=20)
    _run(tiny_cfg("skill_critic", **base), sm)
    path = tmp_path / "r" / "checkpoint.pt"
    state = safe_torch_load(path)
    for name in ADDED_PARAMS:
        del state["config"][name]
    torch.save(state, path)
    assert AlgoConfig.from_saved(state["config"]).max_step_reward == 0.0
    with pytest.raises(TypeError):
        AlgoConfig.from_params(state["config"])
    out = _run(tiny_cfg("skill_critic", **dict(base, total_steps=70, resume=True)), sm)
    assert out["env_steps"] == 70
    with pytest.raises(CheckpointMismatchError, match="max_step_reward"):  # a real change is still refused
        _run(tiny_cfg("skill_critic", **dict(base, total_steps=90, resume=True, max_step_reward=1.0)), sm)


def test_sampled_evaluation_rollouts_repeat_and_leave_the_agents_randomness_alone():
    """evaluation_rollouts(hl_sample/ll_sample): each level samples only when asked, a sampled episode is
    the same whatever ran before it, and the agent's generators end where they started."""
    from skill_critic_ros.core.runner import evaluation_rollouts

    class Recording(ToyPointEnv):
        def __init__(self):
            super().__init__(30)
            self.actions = []

        def step(self, action):
            self.actions.append(np.asarray(action, np.float64).copy())
            return super().step(action)

    spec = ToyPointEnv().spec
    agent = Agent.build(tiny_cfg("skill_critic"), spec, tiny_skill_model(spec, H=H), 0)
    agent.ll_finetune = True  # act with the LL policy (after the warm-up), which samples
    zs = []
    select = agent.select_skill
    agent.select_skill = lambda obs, deterministic=False: zs.append(select(obs, deterministic)) or zs[-1]

    def actions_and_skills(episodes=2, **kw):
        env = Recording()
        zs.clear()
        before = agent.hl_gen.get_state(), agent.ll_gen.get_state()
        evaluation_rollouts(agent, env, episodes, 0, **kw)
        assert torch.equal(agent.hl_gen.get_state(), before[0]) and torch.equal(agent.ll_gen.get_state(), before[1])
        return np.array(env.actions), np.array(zs)

    a_mean, z_mean = actions_and_skills()
    a_hl, z_hl = actions_and_skills(hl_sample=True)
    a_ll, z_ll = actions_and_skills(ll_sample=True)
    a_both, z_both = actions_and_skills(hl_sample=True, ll_sample=True)
    assert a_mean.shape == a_hl.shape == a_ll.shape == a_both.shape == (60, 2)
    np.testing.assert_array_equal(a_mean, actions_and_skills()[0])  # the evaluation itself is unchanged
    # the HL samples only with hl_sample; the LL samples only with ll_sample
    assert not np.allclose(z_hl, z_mean) and np.array_equal(z_both[:1], z_hl[:1])  # same draw, same state
    np.testing.assert_array_equal(z_ll[:1], z_mean[:1])  # same state, same mean skill
    assert not np.allclose(a_ll, a_mean) and not np.allclose(a_both, a_hl)
    # a sampled episode repeats, also when other episodes (and other sampling) ran before it
    np.testing.assert_array_equal(actions_and_skills(hl_sample=True, ll_sample=True)[0], a_both)
    a_one, _ = actions_and_skills(episodes=1, hl_sample=True, ll_sample=True)
    np.testing.assert_array_equal(a_one, a_both[:30])


def test_a_run_resumes_from_a_copied_stage1_and_refuses_another(tmp_path):
    """A copied (or moved) runs root: the checkpoint names the old skill checkpoint path; resuming with the
    same model at another path continues the run, a different model at that path is refused."""
    sm = tiny_skill_model(ToyPointEnv().spec, H=H)
    spec = ToyPointEnv().spec
    first, copy, other = tmp_path / "a" / "skills.pt", tmp_path / "b" / "skills.pt", tmp_path / "c" / "skills.pt"
    for p in (first, copy, other):
        p.parent.mkdir()
    save_skill_checkpoint(first, sm, {"env_spec": spec.to_dict(), "made": "first"})
    save_skill_checkpoint(copy, sm, {"env_spec": spec.to_dict(), "made": "again"})  # same weights, other meta
    save_skill_checkpoint(other, tiny_skill_model(spec, H=H, seed=1), {"env_spec": spec.to_dict()})
    base = dict(hl_warmup_steps=20, learning_starts=8, log_interval=10)
    full = _run(tiny_cfg("skill_critic", total_steps=60, run_dir=str(tmp_path / "full"), skill_checkpoint=str(first),
                         **base), sm)
    _run(tiny_cfg("skill_critic", total_steps=30, run_dir=str(tmp_path / "moved"), skill_checkpoint=str(first),
                  **base), sm)
    moved = _run(tiny_cfg("skill_critic", total_steps=60, run_dir=str(tmp_path / "moved"), resume=True,
                          skill_checkpoint=str(copy), **base), sm)
    sa, sb = full["learner"].state_dict(), moved["learner"].state_dict()
    sa.pop("config"), sb.pop("config")
    assert_same_state(sa, sb)
    with pytest.raises(CheckpointMismatchError, match="skill_checkpoint.*other content"):
        _run(tiny_cfg("skill_critic", total_steps=90, run_dir=str(tmp_path / "moved"), resume=True,
                      skill_checkpoint=str(other), **base), sm)
    copy.unlink()  # the checkpoint's own file gone and another one named: nothing to compare, refused
    with pytest.raises(CheckpointMismatchError, match="skill_checkpoint"):
        _run(tiny_cfg("skill_critic", total_steps=90, run_dir=str(tmp_path / "moved"), resume=True,
                      skill_checkpoint=str(first).replace("/a/", "/gone/"), **base), sm)


def test_demonstrations_at_another_path_count_as_the_same_input_by_content(tmp_path):
    """runner.same_input_content('dataset', ...): the same data written twice (other 'created' time) is
    the same input; other data, or a missing file, is not."""
    from sim_bridge.dataset import write_dataset
    from skill_critic_ros.core.runner import same_input_content
    from test_dataset import META, make_episodes

    a = write_dataset(tmp_path / "a.h5", make_episodes(seed=0), META)
    b = write_dataset(tmp_path / "b.h5", make_episodes(seed=0), META)
    c = write_dataset(tmp_path / "c.h5", make_episodes(seed=1), META)
    assert same_input_content("dataset", str(a), str(b))
    assert not same_input_content("dataset", str(a), str(c))
    assert not same_input_content("dataset", str(a), str(tmp_path / "gone.h5"))
