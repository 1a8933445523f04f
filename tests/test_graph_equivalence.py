"""The node graph learns exactly what the in-process runner learns, bit for bit.

Four processes -- sim_bridge (lockstep, step gate, episode_seeds: derived), skill_selector, ll_policy,
trainer -- train skill_critic for 300 env steps on the maze (60-step episodes, so five episode ends; HL
warm-up until 150; updates from step 40; weights synced every 100 env steps and at the end of the
warm-up) from a tiny Stage 1 checkpoint made here. Then ``run_training`` does the same in-process with
the same parameters. The trainer node's checkpoint and the runner's must hold identical learner state:
every stored transition of both replay buffers, every network weight, optimiser moment, temperature,
counter and RNG state.
"""
from __future__ import annotations

import dataclasses

from graph_helpers import LL_POLICY, SELECTOR, SIM, TASK, TRAINER, node_cmd, write_tiny_skills
from ros_helpers import Child
from stage2_helpers import assert_same_state
from sim_bridge import make_env
from skill_critic_ros.core.algo import AlgoConfig
from skill_critic_ros.core.io import safe_torch_load
from skill_critic_ros.core.runner import fork_state, load_skill_model, run_training

MAX_STEPS, TOTAL, SEED = 60, 300, 3


def test_graph_stores_and_learns_exactly_what_the_runner_does(tmp_path):
    spec = make_env(TASK, max_episode_steps=MAX_STEPS).spec
    skills = write_tiny_skills(tmp_path / "skills.pt", spec, seed=1)
    common = dict(
        task=TASK, algo="skill_critic", seed=SEED, skill_checkpoint=str(skills), max_episode_steps=MAX_STEPS,
        total_steps=TOTAL, hl_warmup_steps=150, learning_starts=40, hl_updates_per_skill=1.0,
        ll_updates_per_step=0.5, policy_sync_interval=100, batch_size_hl=16, batch_size_ll=16,
        replay_size_hl=500, replay_size_ll=2000, critic_hidden=[32, 32], actor_hidden=[32, 32], delta_a=5.0,
        eval_interval=150, eval_episodes=1, checkpoint_interval=0, log_interval=50, progress_interval_s=0.0,
        tensorboard=False, warmup_checkpoint=True,
    )

    def p(d: dict) -> list[str]:
        return [f"{k}:={v!r}" if isinstance(v, list) else f"{k}:={v}" for k, v in d.items()]

    shaping = {k: common[k] for k in ("algo", "seed", "skill_checkpoint")}
    children = {
        "sim": Child(node_cmd(SIM, f"task:={TASK}", f"max_episode_steps:={MAX_STEPS}", f"seed:={SEED}",
                              "episode_seeds:=derived", "step_gate:=true", "wait_for_subscribers:=3",
                              "action_timeout:=60.0", "metrics_period:=0.0"), tmp_path / "sim.log"),
        "selector": Child(node_cmd(SELECTOR, *p(shaping)), tmp_path / "selector.log"),
        "ll_policy": Child(node_cmd(LL_POLICY, *p(shaping), "actor_hidden:=[32, 32]"), tmp_path / "ll.log"),
        "trainer": Child(node_cmd(TRAINER, *p({**common, "run_dir": str(tmp_path / "graph")})),
                         tmp_path / "trainer.log"),
    }
    try:
        rc = children["trainer"].wait(timeout=240)  # exits by itself after total_steps
        assert rc == 0, children["trainer"].log[-4000:]
    finally:
        codes = {name: c.stop() for name, c in children.items()}
    assert all(c == 0 for c in codes.values()), codes
    trainer_log, sim_log = children["trainer"].log, children["sim"].log
    assert f"done: {TOTAL} env steps" in trainer_log, trainer_log[-3000:]
    assert "sim/action_timeouts=0" in sim_log, sim_log[-2000:]  # every action came from ll_policy

    cfg = AlgoConfig.resolve(overrides={**common, "run_dir": str(tmp_path / "runner")})
    run_training(cfg, write=lambda line: None)

    graph = safe_torch_load(tmp_path / "graph" / "checkpoint.pt")
    runner = safe_torch_load(tmp_path / "runner" / "checkpoint.pt")
    g, r = graph["learner"], runner["learner"]
    assert g.pop("config")["run_dir"] != r.pop("config")["run_dir"]
    assert graph["env_steps"] == runner["env_steps"] == TOTAL
    # the run did what it should exercise: five episode ends, updates on both levels, several syncs
    assert g["replay_ll"]["size"] == TOTAL and g["replay_hl"]["size"] >= TOTAL // 4
    assert g["hl"]["updates"] > 0 and g["ll"]["updates"] > 0 and graph["weights_version"] >= 3
    assert_same_state(g["replay_ll"], r["replay_ll"], "replay_ll")  # the stored transitions first (clearer failure)
    assert_same_state(g["replay_hl"], r["replay_hl"], "replay_hl")
    assert_same_state(g, r, "learner")
    assert_same_state(graph["assembler"], runner["assembler"], "assembler")
    # the fork point (warmup_checkpoint): both kept the learner as it stood when the warm-up ended
    gw, rw = (safe_torch_load(tmp_path / d / "checkpoint_warmup.pt") for d in ("graph", "runner"))
    assert gw["env_steps"] == rw["env_steps"] == 150 and gw["learner"]["ll"]["updates"] == 0
    forked = fork_state(gw, dataclasses.replace(cfg, delta_a=2.0), spec, load_skill_model(cfg, spec))
    assert forked["format"] == gw["format"] and "acting_agent" not in forked  # the node resumes its own format
    assert forked["config"]["delta_a"] == forked["learner"]["config"]["delta_a"] == 2.0
    for s in (gw, rw):
        s["learner"].pop("config")
    assert_same_state(gw["learner"], rw["learner"], "warm-up learner")


def test_flat_sac_runs_without_a_selector_and_the_trainer_resumes(tmp_path):
    """sac: sim_bridge, ll_policy (nz = 0) and trainer only, equal to the runner; then the whole graph is
    restarted with resume: true and the trainer continues its run from the checkpoint."""
    common = dict(
        task=TASK, algo="sac", seed=2, max_episode_steps=50, total_steps=150, learning_starts=30,
        ll_updates_per_step=0.5, policy_sync_interval=50, batch_size_ll=16, replay_size_hl=10, replay_size_ll=1000,
        critic_hidden=[32, 32], actor_hidden=[32, 32], eval_interval=0, eval_episodes=1, checkpoint_interval=100,
        log_interval=50, progress_interval_s=0.0, tensorboard=False, run_dir=str(tmp_path / "graph"),
    )

    def graph(trainer_overrides: dict, tag: str) -> dict[str, Child]:
        args = {**common, **trainer_overrides}
        return {
            "sim": Child(node_cmd(SIM, f"task:={TASK}", "max_episode_steps:=50", "seed:=2", "episode_seeds:=derived",
                                  "step_gate:=true", "wait_for_subscribers:=2", "action_timeout:=60.0",
                                  "metrics_period:=0.0"), tmp_path / f"sim_{tag}.log"),
            "ll_policy": Child(node_cmd(LL_POLICY, "algo:=sac", "seed:=2", "actor_hidden:=[32, 32]"),
                               tmp_path / f"ll_{tag}.log"),
            "trainer": Child(node_cmd(TRAINER, *[f"{k}:={v!r}" if isinstance(v, list) else f"{k}:={v}"
                                                 for k, v in args.items()]), tmp_path / f"trainer_{tag}.log"),
        }

    def run(children: dict[str, Child]) -> str:
        try:
            rc = children["trainer"].wait(timeout=240)
            assert rc == 0, children["trainer"].log[-4000:]
        finally:
            codes = {name: c.stop() for name, c in children.items()}
        assert all(c == 0 for c in codes.values()), codes
        assert "sim/action_timeouts=0" in children["sim"].log
        return children["trainer"].log

    run(graph({}, "first"))
    first = safe_torch_load(tmp_path / "graph" / "checkpoint.pt")
    run_training(AlgoConfig.resolve(overrides={**common, "run_dir": str(tmp_path / "runner")}), write=lambda line: None)
    runner = safe_torch_load(tmp_path / "runner" / "checkpoint.pt")
    g, r = first["learner"], runner["learner"]
    g.pop("config"), r.pop("config")
    assert g["replay_hl"] is None and g["replay_ll"]["size"] == 150 and g["ll"]["updates"] == 60
    assert_same_state(g, r, "learner")

    log = run(graph({"resume": True, "total_steps": 200}, "resumed"))
    assert "resumed at env step 150" in log and "done: 200 env steps" in log
    resumed = safe_torch_load(tmp_path / "graph" / "checkpoint.pt")
    assert resumed["env_steps"] == 200 and resumed["learner"]["replay_ll"]["size"] == 200
    assert resumed["learner"]["ll"]["updates"] == 85  # 0.5 per env step after learning_starts = 30
    assert resumed["weights_version"] > first["weights_version"]
    kept = {k: v[:150] for k, v in resumed["learner"]["replay_ll"]["data"].items()}
    assert_same_state(kept, first["learner"]["replay_ll"]["data"], "replay kept across the restart")
