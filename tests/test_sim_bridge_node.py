"""sim_bridge node as a child process (maze env), driven by a test node over the real topic contract.

The driver creates its action publisher first and subscribes to ``state`` only once that publisher is
matched, so that sim_bridge (which starts when ``state`` has a subscriber) cannot publish tick 0 before
our actions can reach it. Every wait has a deadline; nothing sleeps.
"""
from __future__ import annotations

import math
import signal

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
from ros_helpers import Child, ros_session, sim_bridge_cmd, spin_until
from sim_bridge import make_env
from skill_critic_ros.procman import STACK_DUMP_SIGNAL

TASK = "diagonal_maze"
DT_NS = 10_000_000  # params/sim_bridge.yaml: dt = 0.01


def policy(tick: int) -> np.ndarray:
    """Deterministic test actions (inside [-1, 1], both signs)."""
    return np.array([0.9 * math.sin(0.1 * tick), 0.9 * math.cos(0.07 * tick)], np.float32)


@pytest.fixture
def driver():
    """``driver(name, child)`` waits until the sim_bridge child is up, then makes a Driver in a fresh rclpy
    context (see ros_helpers.ros_session for why). Everything is closed after the test."""
    made = []

    def make(name: str, child: Child) -> "Driver":
        child.wait_for_output("up, mode=", 60)
        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        made.append((Driver(name, ctx), ctx))
        return made[-1][0]

    yield make
    for d, ctx in made:
        d.close()
        rclpy.try_shutdown(context=ctx)


class Driver:
    """Test node: records every state/metrics/clock message; the test decides what to answer."""

    def __init__(self, name: str, context: rclpy.Context) -> None:
        self.node = rclpy.create_node(name, context=context)
        self.ex = SingleThreadedExecutor(context=context)
        self.ex.add_node(self.node)
        self.states: list[state_msg.State] = []
        self.metrics: list[dict] = []
        self.clock_ns: list[int] = []
        self.env_info = None
        self.on_state = None  # callback(State) set by the test
        n = self.node
        self.action_pub = n.create_publisher(JointState, topics.ACTION, qos.ACTION)
        self.reset_pub = n.create_publisher(Int64, topics.RESET, qos.RESET)
        self.permit_pub = n.create_publisher(UInt64, topics.STEP_PERMIT, qos.STEP_PERMIT)
        n.create_subscription(JointState, topics.METRICS,
                              lambda m: self.metrics.append(metrics_msg.decode(m).values), qos.METRICS)
        n.create_subscription(Clock, topics.CLOCK, lambda m: self.clock_ns.append(clock_msg.decode(m)), qos.CLOCK)
        n.create_subscription(String, topics.ENV_SPEC,
                              lambda m: setattr(self, "env_info", env_spec_msg.decode(m)), qos.ENV_SPEC)

    def connect(self, child: Child) -> None:
        spin_until(self.ex, lambda: self.action_pub.get_subscription_count() > 0, 60, "sim_bridge's action "
                   "subscription", child)
        self.node.create_subscription(JointState, topics.STATE, self._state_cb, qos.STATE)

    def _state_cb(self, m) -> None:
        s = state_msg.decode(m)
        self.states.append(s)
        if self.on_state is not None:
            self.on_state(s)

    def act(self, s: state_msg.State, a: np.ndarray) -> None:
        self.action_pub.publish(action_msg.encode(s.tick, s.episode, a, s.stamp_ns))

    def latest_metric(self, label: str) -> float:
        return next((m[label] for m in reversed(self.metrics) if label in m), -1.0)

    def close(self) -> None:
        self.ex.shutdown(timeout_sec=0.0)
        self.node.destroy_node()


def test_lockstep_every_tick_accounted_for(driver, tmp_path):
    max_steps, n_ticks, reset_at, bad_at = 40, 260, 150, 100
    child = Child(sim_bridge_cmd(f"task:={TASK}", f"max_episode_steps:={max_steps}", "seed:=5",
                                 "action_timeout:=60.0", "metrics_period:=0.2"), tmp_path / "sim.log")
    d = driver("lockstep_driver", child)
    sent: dict[int, np.ndarray] = {}

    def answer(s: state_msg.State) -> None:
        if s.done or s.tick >= n_ticks:
            return
        if s.tick == reset_at:  # external seeded reset instead of an action
            d.reset_pub.publish(reset_msg.encode(9))
            return
        if s.tick == bad_at:  # malformed and stale actions first: dropped, counted, no crash
            d.action_pub.publish(action_msg.encode(s.tick, s.episode, [0.1, 0.2, 0.3]))  # wrong size
            bad = action_msg.encode(s.tick, s.episode, [0.1, 0.2])
            bad.position[2] = float("nan")
            d.action_pub.publish(bad)
            d.action_pub.publish(action_msg.encode(s.tick - 1, s.episode, [0.1, 0.2]))  # stale tick
            d.action_pub.publish(action_msg.encode(s.tick + 5, s.episode, [0.1, 0.2]))  # future tick
        sent[s.tick] = policy(s.tick)
        d.act(s, sent[s.tick])

    d.on_state = answer
    try:
        d.connect(child)
        spin_until(d.ex, lambda: len(d.states) > n_ticks, 120, f"{n_ticks} ticks", child)
        spin_until(d.ex, lambda: d.latest_metric("sim/dropped/action/malformed") >= 2
                   and d.latest_metric("sim/dropped/action/stale") >= 1, 30, "drop counters", child)
        spin_until(d.ex, lambda: d.env_info is not None and d.clock_ns and d.clock_ns[-1] >= n_ticks * DT_NS,
                   30, "env_spec and /clock", child)
    finally:
        rc = child.stop()
    assert rc == 0, child.log

    states = d.states
    # every tick exactly once, in order
    assert [s.tick for s in states] == list(range(len(states)))
    # episodes: steps count up by one, truncation exactly at the time limit, then step 0 of the next episode
    for prev, s in zip(states, states[1:]):
        if prev.done or s.tick == reset_at + 1:
            assert (s.episode, s.step, s.reward, s.done) == (prev.episode + 1, 0, 0.0, False)
        else:
            assert (s.episode, s.step) == (prev.episode, prev.step + 1)
        # every step was made with the answered tick's own action (-1 only at step 0)
        assert s.action_tick == (prev.tick if s.step > 0 else -1)
        assert s.truncated == (s.step == max_steps) and not s.terminated
        assert s.stamp_ns == s.tick * DT_NS
    assert sum(s.truncated for s in states) >= 5
    after_reset = states[reset_at + 1]
    assert after_reset.seed == 9 and states[0].seed == 5 and states[max_steps + 1].seed is None

    # the node applied exactly our actions: replay them on a local env, compare every state's content
    env = make_env(TASK, max_episode_steps=max_steps)
    for s, nxt in zip(states, states[1:]):
        if s.step == 0:
            obs, _ = env.reset(seed=s.seed)  # natural resets are unseeded: the env's stream continues
            assert np.array_equal(s.obs, obs), f"tick {s.tick}"
        if nxt.step == 0:
            continue  # s ended its episode (time limit, or the external reset)
        obs, r, term, trunc, _ = env.step(sent[s.tick])
        assert np.array_equal(nxt.obs, obs) and (nxt.reward, nxt.terminated, nxt.truncated) == (r, term, trunc), \
            f"tick {nxt.tick}"

    m = d.metrics[-1]
    assert m["sim/dropped/action/malformed"] == 2 and m["sim/dropped/action/stale"] == 1
    assert m["sim/dropped/action/mismatched"] == 1 and m["sim/action_timeouts"] == 0
    assert d.env_info.spec.obs_labels == states[0].obs_labels and d.env_info.dt == 0.01
    assert all(t % DT_NS == 0 for t in d.clock_ns) and d.clock_ns == sorted(d.clock_ns)
    assert "/sim_bridge up, mode=lockstep" in child.log


def test_lockstep_timeout_applies_zeros(driver, tmp_path):
    child = Child(sim_bridge_cmd(f"task:={TASK}", "seed:=1", "action_timeout:=0.02", "metrics_period:=0.1"),
                  tmp_path / "sim.log")
    d = driver("timeout_driver", child)  # never answers
    try:
        d.connect(child)
        spin_until(d.ex, lambda: len(d.states) >= 6 and d.latest_metric("sim/action_timeouts") >= 5, 60,
                   "ticks advanced by timeouts", child)
    finally:
        rc = child.stop()
    assert rc == 0
    env = make_env(TASK)
    obs, _ = env.reset(seed=1)
    for s in d.states[:6]:
        assert np.array_equal(s.obs, obs)
        assert s.action_tick == -1  # the state says no policy action made the step into it
        obs = env.step(np.zeros(2, np.float32))[0]
    assert "applied the safe action" in child.log


def test_step_gate_holds_the_clock(driver, tmp_path):
    child = Child(sim_bridge_cmd(f"task:={TASK}", "step_gate:=true", "action_timeout:=60.0", "metrics_period:=0.05"),
                  tmp_path / "sim.log")
    d = driver("gate_driver", child)
    d.on_state = lambda s: d.act(s, policy(s.tick)) if not s.done else None
    try:
        d.connect(child)
        for permit in (10, 25):
            d.permit_pub.publish(permit_msg.encode(permit))
            spin_until(d.ex, lambda: d.states and d.states[-1].tick == permit, 60, f"tick {permit}", child)
            # the node itself reports that it stays at the permitted tick over three metrics periods
            spin_until(d.ex, lambda: sum(m["sim/tick"] == permit for m in d.metrics) >= 3, 30,
                       f"three metrics messages at tick {permit}", child)
            assert max(m["sim/tick"] for m in d.metrics) == permit and d.states[-1].tick == permit
            # a permit giver that subscribes only now (a restarted trainer) learns the tick held back
            requests: list[int] = []
            d.node.create_subscription(UInt64, topics.STEP_REQUEST,
                                       lambda m: requests.append(request_msg.decode(m).next_tick), qos.STEP_REQUEST)
            spin_until(d.ex, lambda: requests, 30, "the latched step_request", child)
            assert requests == [permit + 1]
    finally:
        rc = child.stop()
    assert rc == 0
    assert [s.tick for s in d.states] == list(range(26))


def test_free_run_steps_without_actions(driver, tmp_path):
    child = Child(sim_bridge_cmd(f"task:={TASK}", "mode:=free_run", "free_run_rate:=200.0", "seed:=2"),
                  tmp_path / "sim.log")
    d = driver("free_driver", child)
    try:
        d.connect(child)
        spin_until(d.ex, lambda: len(d.states) >= 30, 60, "30 free-running ticks", child)
    finally:
        rc = child.stop()
    assert rc == 0
    ticks = [s.tick for s in d.states]
    assert ticks == list(range(ticks[0], ticks[0] + len(ticks)))  # reliable: no gaps once subscribed


@pytest.mark.parametrize("param,expected", [
    ("action_timeout:=-1.0", "sim_bridge.action_timeout' = -1.0: allowed float in [0.01, 3600.0]"),
    ("mode:=fast", "sim_bridge.mode' = 'fast': allowed one of 'lockstep', 'free_run'"),
    ("task:=no_such_maze", "sim_bridge.task' = 'no_such_maze'"),
    ("bogus:=1", "unknown parameter 'sim_bridge.bogus'"),
])
def test_bad_parameter_fails_at_startup_naming_it(tmp_path, param, expected):
    child = Child(sim_bridge_cmd(param), tmp_path / "sim.log")
    rc = child.wait(timeout=60)
    assert rc == 2 and expected in child.log, child.log


def test_sigint_before_start_exits_zero(tmp_path):
    child = Child(sim_bridge_cmd(f"task:={TASK}", "wait_for_subscribers:=5"), tmp_path / "sim.log")
    child.wait_for_output("up, mode=", 60)
    with ros_session() as ctx:
        node = rclpy.create_node("sigint_probe", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        pub = node.create_publisher(JointState, topics.ACTION, qos.ACTION)
        try:
            spin_until(ex, lambda: pub.get_subscription_count() > 0, 60, "sim_bridge up", child)
        finally:
            ex.shutdown(timeout_sec=0.0)
            node.destroy_node()
    child.proc.send_signal(signal.SIGINT)
    assert child.wait(timeout=20) == 0, child.log


def test_the_stack_dump_signal_prints_every_thread_and_the_node_goes_on(tmp_path):
    """SIGUSR1 (procman.STACK_DUMP_SIGNAL, what the process manager sends a node that hangs past its stop
    deadline) prints the Python stack of each thread; the node keeps running and still exits 0 on SIGINT."""
    child = Child(sim_bridge_cmd(f"task:={TASK}", "wait_for_subscribers:=5"), tmp_path / "sim.log")
    child.wait_for_output("up, mode=", 60)
    child.proc.send_signal(STACK_DUMP_SIGNAL)
    child.wait_for_output("in run_node", 30)  # the main thread's frames, down to the node's main loop
    assert "Current thread" in child.log or "Thread 0x" in child.log
    assert child.proc.poll() is None
    child.proc.send_signal(signal.SIGINT)
    assert child.wait(timeout=20) == 0, child.log
