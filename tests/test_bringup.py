"""skill_critic_bringup: parameter routing, the plan of each mode, and the graph it runs (train, infer,
a node that crashes, SIGINT)."""
from __future__ import annotations

import signal
import sys
import threading

import numpy as np
import pytest

from ros_helpers import Child
from skill_critic_ros import bringup, config
from skill_critic_ros.config import ParamError

TINY = ("learning_starts:=50", "hl_warmup_steps:=150", "batch_size_hl:=16", "batch_size_ll:=16",
        "critic_hidden:=[32, 32]", "eval_interval:=0", "eval_episodes:=1", "checkpoint_interval:=0",
        "tensorboard:=false", "max_episode_steps:=100", "progress_interval_s:=0.0")


def plan_of(*argv: str) -> bringup.Plan:
    return bringup.make_plan(bringup.parse_args(list(argv) + ["--log-dir", "/tmp/unused"]))


# --------------------------------------------------------------------------------- the plan ---
@pytest.mark.parametrize("value", [True, False, 3, -1, 2.5, 1e-3, 0.0, "abc", "1e3", "true", "", "a b", "x:y",
                                   [256, 256], [0.5, 1.0], "/tmp/run dir/{task}"])
def test_format_value_reads_back_as_the_same_value(value):
    assert config.parse_value(bringup.format_value(value)) == value


def test_train_plan_nodes_and_mode_parameters():
    plan = plan_of("train", "--task", "curvy_tunnel", "--algo", "spirl")
    assert [n.name for n in plan.nodes] == ["sim_bridge", "skill_selector", "ll_policy", "trainer"]
    assert plan.node("sim_bridge").params == {"task": "curvy_tunnel", "step_gate": True, "episode_seeds": "derived",
                                              "wait_for_subscribers": 3}
    assert plan.node("trainer").params == {"task": "curvy_tunnel", "algo": "spirl"}
    assert plan.node("ll_policy").params == {"algo": "spirl"}
    assert plan.files == [str(config.task_params_file("curvy_tunnel"))]
    argv = plan.node("trainer").argv(plan.files, "/robot1")
    assert argv[1:4] == ["-m", "skill_critic_ros.nodes.trainer", "--ros-args"]
    assert argv[4:8] == ["-r", "__ns:=/robot1", "--params-file", plan.files[0]]
    assert argv[8:] == ["-p", "algo:=spirl", "-p", "task:=curvy_tunnel"]


def test_hl_policy_obs_reaches_the_trainer_and_both_policy_nodes():
    """A plain -p name goes to every node that declares it: the HL policy's inputs must agree graph-wide."""
    plan = plan_of("train", "-p", "hl_policy_obs:=prior", "-p", "hl_critic_obs:=pos_x,pos_y")
    for name in ("trainer", "skill_selector", "ll_policy"):
        assert plan.node(name).params["hl_policy_obs"] == "prior", name
    assert plan.node("trainer").params["hl_critic_obs"] == "pos_x,pos_y"  # the critic lives in the trainer only
    assert "hl_critic_obs" not in plan.node("skill_selector").params


def test_ll_policy_obs_reaches_the_trainer_and_both_policy_nodes():
    """The same for the LL policy's inputs (the policy nodes build both policies of the Agent)."""
    plan = plan_of("train", "-p", "ll_policy_obs:=decoder", "-p", "ll_critic_obs:=pos_x,pos_y,vel_x,vel_y")
    for name in ("trainer", "skill_selector", "ll_policy"):
        assert plan.node(name).params["ll_policy_obs"] == "decoder", name
    assert plan.node("trainer").params["ll_critic_obs"] == "pos_x,pos_y,vel_x,vel_y"  # Q^a: the trainer only
    assert "ll_critic_obs" not in plan.node("ll_policy").params


def test_flat_algorithms_run_without_the_skill_selector_and_gym_tasks_on_gym_bridge():
    assert [n.name for n in plan_of("train", "--algo", "sac").nodes] == ["sim_bridge", "ll_policy", "trainer"]
    plan = plan_of("train", "--task", "gym:Pendulum-v1")
    assert plan.nodes[0].name == "gym_bridge" and plan.nodes[0].params["env_id"] == "Pendulum-v1"
    assert plan.files == []  # no task overlay for a gym task


def test_infer_plan_acts_from_the_checkpoint(tmp_path):
    ckpt = tmp_path / "checkpoint.pt"
    ckpt.write_bytes(b"x")
    plan = plan_of("infer", "--checkpoint", str(ckpt))
    assert [n.name for n in plan.nodes] == ["sim_bridge", "skill_selector", "ll_policy"]
    for n in ("skill_selector", "ll_policy"):
        assert plan.node(n).params == {"algo": "skill_critic", "checkpoint": str(ckpt), "wait_for_weights": False,
                                       "deterministic": True, "wait_for_subscribers": 1}
    assert plan.node("sim_bridge").params["step_gate"] is False
    assert plan_of("infer", "--checkpoint", str(ckpt), "--stochastic").node("ll_policy").params["deterministic"] is False


def test_overrides_go_to_the_nodes_that_have_them():
    plan = plan_of("train", "-p", "seed:=3", "-p", "sim_bridge.action_timeout:=2.0", "-p", "trainer.seed:=4",
                   "-p", "total_steps:=500", "-p", "use_sim_time:=true")
    assert {n.name: n.params.get("seed") for n in plan.nodes} == {"sim_bridge": 3, "skill_selector": 3,
                                                                  "ll_policy": 3, "trainer": 4}
    assert plan.node("sim_bridge").params["action_timeout"] == 2.0
    assert plan.node("trainer").params["total_steps"] == 500 and "total_steps" not in plan.node("ll_policy").params
    assert all(n.params["use_sim_time"] is True for n in plan.nodes)  # rclpy's own parameter: every node


@pytest.mark.parametrize("argv,message", [
    (["-p", "no_such:=1"], "no node of this graph"),
    (["-p", "trainer.no_such:=1"], "'trainer' has no parameter 'no_such'"),
    (["-p", "step_gate:=false"], "sim_bridge.step_gate is set by 'train' mode"),
    (["--algo", "sac", "-p", "skill_selector.seed:=1"], "no node of this graph"),
    (["--params-file", "/nonexistent.yaml"], "no such file"),
])
def test_bad_overrides_are_refused_before_anything_starts(argv, message):
    with pytest.raises(ParamError, match=message):
        plan_of("train", *argv)


def test_bad_arguments_exit_2(capsys, tmp_path):
    assert bringup.main(["infer"]) == 2  # no --checkpoint
    assert bringup.main(["train", "-p", "bogus"]) == 2
    assert bringup.main(["train", "-p", "no_such:=1", "--log-dir", str(tmp_path)]) == 2
    assert "no node of this graph" in capsys.readouterr().err


# -------------------------------------------------------------------------------- the graph ---
@pytest.fixture(scope="module")
def tiny_skills(tmp_path_factory):
    from graph_helpers import write_tiny_skills
    from sim_bridge import make_env

    return write_tiny_skills(tmp_path_factory.mktemp("skills") / "skills.pt", make_env("diagonal_maze").spec)


def bringup_cmd(*argv: str) -> list[str]:
    return [sys.executable, "-m", "skill_critic_ros.bringup", *argv]


def tiny_params(skills, run_dir, total: int) -> list[str]:
    out = []
    for p in (f"skill_checkpoint:={skills}", f"run_dir:={run_dir}", f"total_steps:={total}", *TINY):
        out += ["-p", p]
    return out


def test_train_until_the_trainer_finishes_then_infer_from_its_checkpoint(tmp_path, tiny_skills):
    run_dir = tmp_path / "run"
    train = Child(bringup_cmd("train", *tiny_params(tiny_skills, run_dir, 300)), tmp_path / "train.log")
    assert train.wait(timeout=120) == 0, train.log[-5000:]
    log = train.log
    assert "stopped after" in log and "(the trainer finished)" in log
    assert "sim_bridge=0, skill_selector=0, ll_policy=0, trainer=0" in log
    assert (run_dir / "checkpoint.pt").is_file()
    for n in ("sim_bridge", "skill_selector", "ll_policy", "trainer"):  # per-node logs, default <run_dir>/logs
        assert "shutting down:" in (run_dir / "logs" / f"{n}.log").read_text()
    assert "[trainer       ] " in log and "[sim_bridge    ] " in log  # prefixed output

    record = tmp_path / "episodes.npz"
    infer = Child(bringup_cmd("infer", "--checkpoint", str(run_dir / "checkpoint.pt"), "--episodes", "2",
                              "--record", str(record), "-p", f"skill_checkpoint:={tiny_skills}",
                              "-p", "sim_bridge.max_episode_steps:=100"), tmp_path / "infer.log")
    assert infer.wait(timeout=120) == 0, infer.log[-5000:]
    log = infer.log
    assert "episode 1/2" in log and "episode 2/2" in log and "2 episode(s): mean return" in log
    assert "sim_bridge=0, skill_selector=0, ll_policy=0" in log and "trainer" not in log.split("starting")[1][:60]
    with np.load(record) as z:
        assert z["episode_0"].shape == (101, 20) and z["episode_1"].shape == (101, 20)  # step 0 .. 100
        assert z["returns"].shape == (2,)
    assert "weights_version=" in (run_dir / "infer_logs" / "ll_policy.log").read_text()
    assert "(sim episode 0)" in log and "(sim episode 1)" in log and "never arrived" not in log

    # full-length episodes: the simulation runs ahead of the monitor in this process (it is outside the
    # lockstep); its deep reader queue (qos.OBSERVER) keeps every state, so the first episodes count
    infer = Child(bringup_cmd("infer", "--checkpoint", str(run_dir / "checkpoint.pt"), "--episodes", "2",
                              "-p", f"skill_checkpoint:={tiny_skills}", "--log-dir", str(tmp_path / "long_logs")),
                  tmp_path / "infer_long.log")
    assert infer.wait(timeout=180) == 0, infer.log[-5000:]
    log = infer.log
    assert "2000 steps" in log and "never arrived" not in log, log[-3000:]
    assert "episode 1/2 (sim episode 0)" in log and "episode 2/2 (sim episode 1)" in log


def test_a_node_that_crashes_stops_the_graph_with_a_failure(tmp_path, tiny_skills, capsys):
    """ll_policy is killed (SIGKILL) once it is up: bring-up stops the others and exits 1 naming it."""
    args = bringup.parse_args(["train", "--log-dir", str(tmp_path / "logs"),
                               *tiny_params(tiny_skills, tmp_path / "run", 10**6)])
    plan = bringup.make_plan(args)

    def kill_ll_policy_when_up(group):
        def killer():
            if group.wait_for_line("ll_policy", lambda ln: "/ll_policy up" in ln, 90) is not None:
                group.kill("ll_policy")
        threading.Thread(target=killer, daemon=True).start()

    rc = bringup.run_graph(plan, args, on_started=kill_ll_policy_when_up)
    out = capsys.readouterr().out
    assert rc == bringup.EXIT_NODE_FAILED, out[-4000:]
    assert "node 'll_policy' exited with status -9 before the end" in out
    assert "trainer=0" in out and "sim_bridge=0" in out and "skill_selector=0" in out  # the others stopped cleanly
    assert "last lines of ll_policy" in out


def test_a_bad_node_parameter_exits_2(tmp_path, tiny_skills):
    child = Child(bringup_cmd("train", "--log-dir", str(tmp_path / "logs"),
                              *tiny_params(tiny_skills, tmp_path / "run", 300),
                              "-p", "trainer.skill_checkpoint:=/nonexistent/skills.pt"), tmp_path / "b.log")
    assert child.wait(timeout=90) == 2, child.log[-4000:]
    assert "node 'trainer' exited with status 2" in child.log and "trainer.skill_checkpoint" in child.log


def test_sigint_stops_every_node_and_exits_130(tmp_path, tiny_skills):
    child = Child(bringup_cmd("train", "--log-dir", str(tmp_path / "logs"),
                              *tiny_params(tiny_skills, tmp_path / "run", 10**6)), tmp_path / "s.log")
    child.wait_for_output("/trainer up", 90)
    child.wait_for_output("step gate: waiting", 60)  # the graph is stepping
    child.proc.send_signal(signal.SIGINT)
    assert child.wait(timeout=60) == 130, child.log[-4000:]
    log = child.log
    assert "(signal SIGINT)" in log and "sim_bridge=0, skill_selector=0, ll_policy=0, trainer=0" in log
    for n in ("sim_bridge", "skill_selector", "ll_policy", "trainer"):
        assert "shutting down:" in (tmp_path / "logs" / f"{n}.log").read_text()
