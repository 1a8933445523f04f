"""gym_bridge: a second simulation node written against the topic contract only (docs/TOPICS.md).

1. Protocol conformance, driven over the real topics like tests/test_sim_bridge_node.py drives sim_bridge:
   every tick once and in order, truncation at the time limit then step 0 of the next episode, external
   seeded reset, drop counters, the safe action on timeouts, the step gate, env_spec and /clock, bad
   parameters.
2. The unchanged skill_selector, ll_policy and trainer nodes train against it on Pendulum-v1 with a tiny
   Stage 1 checkpoint built through the core's API for the env's spec.
"""
from __future__ import annotations

import math
import sys

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Int64, String, UInt64

from msgs_py import action as action_msg
from msgs_py import clock as clock_msg
from msgs_py import env_spec as env_spec_msg
from msgs_py import metrics as metrics_msg
from msgs_py import qos, topics
from msgs_py import reset as reset_msg
from msgs_py import state as state_msg
from msgs_py import step_permit as permit_msg
from msgs_py import step_request as request_msg
from ros_helpers import Child, spin_until

import gymnasium  # noqa: E402,F401  (a pinned runtime dependency: failing here means a broken venv)

from sim_bridge.gym_env import GymEnv  # noqa: E402

ENV_ID = "Pendulum-v1"
DT_NS = 50_000_000  # Pendulum-v1 steps 0.05 s


def gym_bridge_cmd(*params: str) -> list[str]:
    cmd = [sys.executable, "-m", "sim_bridge.gym_node", "--ros-args"]
    for p in params:
        cmd += ["-p", p]
    return cmd


def policy(tick: int) -> np.ndarray:
    return np.array([0.9 * math.sin(0.1 * tick)], np.float32)


class Driver:
    """Test node in its own rclpy context: records state/metrics/clock/env_spec, answers as told."""

    def __init__(self, name: str) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node(name, context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.states: list[state_msg.State] = []
        self.metrics: list[dict] = []
        self.clock_ns: list[int] = []
        self.env_info = None
        self.on_state = None
        n = self.node
        self.action_pub = n.create_publisher(JointState, topics.ACTION, qos.ACTION)
        self.reset_pub = n.create_publisher(Int64, topics.RESET, qos.RESET)
        self.permit_pub = n.create_publisher(UInt64, topics.STEP_PERMIT, qos.STEP_PERMIT)
        n.create_subscription(JointState, topics.METRICS, lambda m: self.metrics.append(metrics_msg.decode(m).values),
                              qos.METRICS)
        n.create_subscription(Clock, topics.CLOCK, lambda m: self.clock_ns.append(clock_msg.decode(m)), qos.CLOCK)
        n.create_subscription(String, topics.ENV_SPEC, lambda m: setattr(self, "env_info", env_spec_msg.decode(m)),
                              qos.ENV_SPEC)

    def connect(self, child: Child) -> None:
        """Subscribe to state once our action publisher is matched (so no action of tick 0 is lost)."""
        spin_until(self.ex, lambda: self.action_pub.get_subscription_count() > 0, 60, "gym_bridge's action "
                   "subscription", child)
        self.node.create_subscription(JointState, topics.STATE, self._on_state, qos.STATE)

    def _on_state(self, m) -> None:
        s = state_msg.decode(m)
        self.states.append(s)
        if self.on_state is not None:
            self.on_state(s)

    def act(self, s, a) -> None:
        self.action_pub.publish(action_msg.encode(s.tick, s.episode, a, s.stamp_ns))

    def latest(self, label: str) -> float:
        return next((m[label] for m in reversed(self.metrics) if label in m), -1.0)

    def close(self) -> None:
        self.ex.shutdown(timeout_sec=0.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def driver():
    made = []

    def make(name: str, child: Child) -> Driver:
        child.wait_for_output(" up, mode=", 60)
        made.append(Driver(name))
        return made[-1]

    yield make
    for d in made:
        d.close()


def test_lockstep_protocol_every_tick_accounted_for(driver, tmp_path):
    max_steps, n_ticks, reset_at, bad_at = 25, 120, 70, 40
    child = Child(gym_bridge_cmd(f"env_id:={ENV_ID}", f"max_episode_steps:={max_steps}", "seed:=5",
                                 "action_timeout:=60.0", "metrics_period:=0.2", "obs_labels:=cos,sin,omega"),
                  tmp_path / "gym.log")
    d = driver("gym_driver", child)
    sent: dict[int, np.ndarray] = {}

    def answer(s) -> None:
        if s.done or s.tick >= n_ticks:
            return
        if s.tick == reset_at:
            d.reset_pub.publish(reset_msg.encode(9))
            return
        if s.tick == bad_at:
            d.action_pub.publish(action_msg.encode(s.tick, s.episode, [0.1, 0.2]))  # wrong size
            nan = action_msg.encode(s.tick, s.episode, [0.1])
            nan.position = [float(nan.position[0]), float(nan.position[1]), math.nan]  # non-finite
            d.action_pub.publish(nan)
            d.action_pub.publish(action_msg.encode(s.tick - 1, s.episode, [0.1]))   # stale
            d.action_pub.publish(action_msg.encode(s.tick + 3, s.episode, [0.1]))   # never published
            d.reset_pub.publish(Int64(data=-3))                                     # malformed reset
        sent[s.tick] = policy(s.tick)
        d.act(s, sent[s.tick])
        if s.tick == bad_at:
            d.act(s, sent[s.tick])  # the first one already stepped the sim: this one is stale

    d.on_state = answer
    try:
        d.connect(child)
        spin_until(d.ex, lambda: len(d.states) > n_ticks, 90, f"{n_ticks} ticks", child)
        spin_until(d.ex, lambda: d.latest("sim/dropped/action/stale") >= 2 and d.latest("sim/reset_requests") >= 1 and d.env_info is not None
                   and d.clock_ns and d.clock_ns[-1] >= n_ticks * DT_NS, 30, "counters, env_spec, /clock", child)
    finally:
        rc = child.stop()
    assert rc == 0, child.log

    states = d.states
    assert [s.tick for s in states] == list(range(len(states)))
    for prev, s in zip(states, states[1:]):
        if prev.done or s.tick == reset_at + 1:
            assert (s.episode, s.step, s.reward, s.done) == (prev.episode + 1, 0, 0.0, False)
        else:
            assert (s.episode, s.step) == (prev.episode, prev.step + 1)
        assert s.action_tick == (prev.tick if s.step > 0 else -1)  # made with the answered tick's action
        assert s.truncated == (s.step == max_steps) and not s.terminated
        assert s.stamp_ns == s.tick * DT_NS
    assert states[0].seed == 5 and states[reset_at + 1].seed == 9 and states[max_steps + 1].seed is None
    assert states[0].obs_labels == ("cos", "sin", "omega")

    # the node applied exactly our actions (scaled onto Pendulum's [-2, 2]): replay on a local env
    env = GymEnv(ENV_ID, max_episode_steps=max_steps)
    for s, nxt in zip(states, states[1:]):
        if s.step == 0:
            obs, _ = env.reset(seed=s.seed)
            assert np.array_equal(s.obs, obs), f"tick {s.tick}"
        if nxt.step == 0:
            continue
        obs, r, term, trunc, _ = env.step(sent[s.tick])
        assert np.array_equal(nxt.obs, obs) and (np.float32(nxt.reward), nxt.truncated) == (np.float32(r), trunc)

    m = d.metrics[-1]
    assert (m["sim/dropped/action/malformed"], m["sim/dropped/action/stale"], m["sim/dropped/action/mismatched"],
            m["sim/dropped/action/duplicate"], m["sim/action_timeouts"]) == (2, 2, 1, 0, 0)
    assert m["sim/reset_requests"] == 1 and m["sim/dropped/reset/malformed"] == 1
    spec = d.env_info.spec
    assert spec.name == ENV_ID and spec.obs_labels == ("cos", "sin", "omega") and d.env_info.dt == 0.05
    assert spec.act_low.tolist() == [-1.0] and spec.act_high.tolist() == [1.0]  # served box (action_scaling)
    assert d.clock_ns == sorted(d.clock_ns) and all(t % DT_NS == 0 for t in d.clock_ns)


def test_timeout_applies_the_safe_action(driver, tmp_path):
    child = Child(gym_bridge_cmd("seed:=1", "action_timeout:=0.02", "metrics_period:=0.1"), tmp_path / "gym.log")
    d = driver("gym_timeout_driver", child)  # never answers
    try:
        d.connect(child)
        spin_until(d.ex, lambda: len(d.states) >= 6 and d.latest("sim/action_timeouts") >= 5, 60,
                   "ticks advanced by timeouts", child)
    finally:
        rc = child.stop()
    assert rc == 0
    env = GymEnv(ENV_ID)
    obs, _ = env.reset(seed=1)
    for s in d.states[:6]:
        assert np.array_equal(s.obs, obs)
        assert s.action_tick == -1  # the state says no policy action made the step into it
        obs = env.step(np.zeros(1, np.float32))[0]  # served 0 = the middle of Pendulum's box = 0 torque
    assert "applied the safe action" in child.log


def test_step_gate_holds_the_clock_and_counts_no_timeout(driver, tmp_path):
    child = Child(gym_bridge_cmd("step_gate:=true", "action_timeout:=0.05", "metrics_period:=0.05"),
                  tmp_path / "gym.log")
    d = driver("gym_gate_driver", child)
    def answer(s) -> None:
        if not s.done:
            d.act(s, policy(s.tick))
        if s.tick == 10:  # held by the gate: a second action for the same tick is a duplicate
            d.act(s, policy(s.tick))

    d.on_state = answer
    try:
        d.connect(child)
        spin_until(d.ex, lambda: d.metrics, 30, "metrics", child)
        assert not d.states  # no permit yet: not even tick 0
        for permit in (10, 25):
            d.permit_pub.publish(permit_msg.encode(permit))
            spin_until(d.ex, lambda: d.states and d.states[-1].tick == permit, 60, f"tick {permit}", child)
            # held for several metrics periods (each longer than the action timeout): no timeout counted
            spin_until(d.ex, lambda: sum(m["sim/tick"] == permit for m in d.metrics) >= 4, 30,
                       f"four metrics messages at tick {permit}", child)
            assert max(m["sim/tick"] for m in d.metrics) == permit
            # the held tick is latched on step_request: a subscriber that comes late still gets it
            requests: list[int] = []
            sub = d.node.create_subscription(UInt64, topics.STEP_REQUEST,
                                             lambda m: requests.append(request_msg.decode(m).next_tick),
                                             qos.STEP_REQUEST)
            spin_until(d.ex, lambda: requests, 30, f"the latched step_request at tick {permit}", child)
            assert requests == [permit + 1]
            d.node.destroy_subscription(sub)
        d.permit_pub.publish(permit_msg.encode(5))  # a lower permit is harmless (high-water mark)
        spin_until(d.ex, lambda: sum(m["sim/tick"] == 25 for m in d.metrics) >= 6, 30, "still at 25", child)
    finally:
        rc = child.stop()
    assert rc == 0
    assert [s.tick for s in d.states] == list(range(26))
    m = d.metrics[-1]
    assert (m["sim/action_timeouts"], m["sim/actions_applied"], m["sim/dropped/action/duplicate"]) == (0, 25, 1)
    assert m["sim/dropped/step_permit/malformed"] == 0


@pytest.mark.parametrize("param,expected", [
    ("env_id:=NoSuchEnv-v0", "gym_bridge.env_id' = 'NoSuchEnv-v0'"),
    ("env_id:=CartPole-v1", "is not a 1-D Box (continuous actions)"),
    ("make_kwargs:=g=9", "gym_bridge.make_kwargs' = 'g=9': not JSON"),
    ("make_kwargs:='[1]'", "gym_bridge.make_kwargs' = '[1]': must be a JSON object"),
    ("obs_labels:=a,b", "2 obs_labels for 3 observation elements"),
    ("action_timeout:=0.0", "gym_bridge.action_timeout' = 0.0: allowed float in [0.01, 3600.0]"),
])
def test_bad_parameter_fails_at_startup_naming_it(tmp_path, param, expected):
    child = Child(gym_bridge_cmd(param), tmp_path / "gym.log")
    rc = child.wait(timeout=60)
    assert rc == 2 and expected in child.log, child.log


def test_gym_env_maps_actions_and_reports_one_episode_end():
    env = GymEnv(ENV_ID, max_episode_steps=3)
    assert env.to_env_action(np.array([1.0])).tolist() == [2.0]
    assert env.to_env_action(np.array([-5.0])).tolist() == [-2.0]  # clipped to the served box first
    assert env.to_env_action(np.array([0.25])).tolist() == [0.5]
    raw = GymEnv(ENV_ID, action_scaling=False)
    assert raw.spec.act_high.tolist() == [2.0] and raw.to_env_action(np.array([1.5])).tolist() == [1.5]
    env.reset(seed=0)
    ends = [env.step(np.zeros(1))[2:4] for _ in range(3)]
    assert ends == [(False, False), (False, False), (False, True)]
    unbounded = GymEnv("MountainCarContinuous-v0", obs_bound=3.0)
    assert np.isfinite(unbounded.spec.obs_low).all() and unbounded.spec.agent_centric == unbounded.spec.obs_labels


# --------------------------------------------------------------------- the unchanged graph on it ---
def test_unchanged_policy_and_trainer_nodes_train_on_pendulum(tmp_path):
    """skill_selector, ll_policy and trainer (as started by skill_critic_bringup) against gym_bridge:
    every env step becomes a stored transition, updates run, and the trainer's weights reach the
    policy nodes (their held version is the trainer's last one, whose weights are the checkpoint's)."""
    import torch

    from graph_helpers import write_tiny_skills
    from msgs_py import weights as weights_msg
    from sim_bridge import make_env
    from skill_critic_ros.core.io import safe_torch_load
    from std_msgs.msg import UInt8MultiArray

    spec = make_env(f"gym:{ENV_ID}").spec
    skills = write_tiny_skills(tmp_path / "pendulum_skills.pt", spec)  # Stage 1 sizes H=4, nz=3, random weights
    run_dir, total = tmp_path / "run", 600  # 3 Pendulum episodes of 200 steps
    cmd = [sys.executable, "-m", "skill_critic_ros.bringup", "train", "--task", f"gym:{ENV_ID}",
           "--log-dir", str(tmp_path / "logs")]
    for p in (f"skill_checkpoint:={skills}", f"run_dir:={run_dir}", f"total_steps:={total}", "learning_starts:=100",
              "hl_warmup_steps:=300", "batch_size_hl:=16", "batch_size_ll:=16", "critic_hidden:=[32, 32]",
              "eval_interval:=0", "eval_episodes:=1", "checkpoint_interval:=0", "tensorboard:=false",
              # tick 0 waits for our watcher too (the bring-up's 3 readers of 'state' + 1): the whole run can
              # take less time than a late DDS match, and a watcher that never matched the trainer saw nothing
              "gym_bridge.wait_for_subscribers:=4"):
        cmd += ["-p", p]
    child = Child(cmd, tmp_path / "bringup.log")
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("weights_watch", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    got: list = []
    weights_sub = node.create_subscription(UInt8MultiArray, topics.policy_weights("ll"),
                                           lambda m: got.append(weights_msg.decode(m, "ll")), qos.POLICY_WEIGHTS)
    try:
        # matched with the trainer's weights publisher first, then release the simulation by subscribing to
        # 'state': every weights version published from tick 0 on reaches us
        spin_until(ex, lambda: weights_sub.get_publisher_count() >= 1, 120, "the trainer's weights publisher", child)
        node.create_subscription(JointState, topics.STATE, lambda m: None, qos.STATE)
        spin_until(ex, lambda: child.proc.poll() is not None, 120, "the bring-up to finish")
    finally:
        ex.shutdown(timeout_sec=0.0)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        rc = child.stop()
    log = child.log
    assert rc == 0 and "the trainer finished" in log, log[-5000:]

    def final(name: str) -> dict[str, float]:
        line = next(ln for ln in reversed(log.splitlines()) if f"[{name}.exit]: shutting down:" in ln)
        pairs = (kv.split("=") for kv in line.split("shutting down: ", 1)[1].split(", "))
        return {k: float(v) for k, v in pairs}

    trainer, sim, ll, sel = final("trainer"), final("gym_bridge"), final("ll_policy"), final("skill_selector")
    assert trainer["train/env_steps"] == total and trainer["train/transitions/ll"] == total
    assert trainer["train/transitions/hl"] == total // 4 and trainer["train/updates"] > 0
    assert trainer["train/foreign_episode_seeds"] == 0 and trainer["train/env_spec_mismatch"] == 0
    assert sim["sim/actions_applied"] == total and sim["sim/action_timeouts"] == 0 and sim["sim/episodes"] == 3
    assert ll["ll_policy/actions_published"] == total and sel["skill_selector/skills_published"] == total // 4
    # weights flowed: both policy nodes hold the trainer's last version, and that version is the checkpoint's
    assert ll["ll_policy/weights_version"] == sel["skill_selector/weights_version"] == trainer["train/weights_version"]
    assert trainer["train/weights_version"] >= total // 100  # a sync every policy_sync_interval = 100 steps
    ckpt = safe_torch_load(run_dir / "checkpoint.pt")
    assert ckpt["learner"]["replay_ll"]["size"] == total
    last = max(got, key=lambda w: w.version)
    assert last.version == trainer["train/weights_version"]
    sent = weights_msg.bytes_to_state_dict(last.payload)
    saved = ckpt["learner"]["agent"]["ll"]
    assert set(sent) == set(saved) and all(torch.equal(sent[k], saved[k]) for k in sent)
    first = min(got, key=lambda w: w.version)
    initial = weights_msg.bytes_to_state_dict(first.payload)
    assert first.version < last.version and not all(torch.equal(initial[k], sent[k]) for k in sent)  # learned
