"""Helpers of the node-graph tests: node command lines, a tiny Stage 1 checkpoint, a test peer node."""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Callable

import rclpy
import torch
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_msgs.msg import String, UInt8MultiArray, UInt64

from msgs_py import action as action_msg
from msgs_py import env_spec as env_spec_msg
from msgs_py import metrics as metrics_msg
from msgs_py import qos, topics
from msgs_py import skill as skill_msg
from msgs_py import state as state_msg
from msgs_py import step_permit as permit_msg
from ros_helpers import Child, spin_until

TASK = "diagonal_maze"
H, NZ = 4, 3


def node_cmd(module: str, *params: str) -> list[str]:
    """Command line of a node module of this checkout with ``-p`` overrides."""
    cmd = [sys.executable, "-m", module, "--ros-args"]
    for p in params:
        cmd += ["-p", p]
    return cmd


SELECTOR = "skill_critic_ros.nodes.skill_selector"
LL_POLICY = "skill_critic_ros.nodes.ll_policy"
TRAINER = "skill_critic_ros.nodes.trainer"
SIM = "sim_bridge.node"


def write_tiny_skills(path: Path, spec, seed: int = 0) -> Path:
    """A randomly initialised, small Stage 1 checkpoint for ``spec`` (H = 4, nz = 3)."""
    from skill_critic_ros.core.skills import SkillModel, SkillModelConfig, save_skill_checkpoint

    torch.manual_seed(seed)
    cfg = SkillModelConfig.from_spec(spec, H=H, nz=NZ, encoder_hidden=16, decoder_hidden=(32, 32),
                                     prior_hidden=(32, 32))
    save_skill_checkpoint(path, SkillModel(cfg).eval(), {"env_spec": spec.to_dict()})
    return path


class Peer:
    """A test node that plays the rest of the graph: publishes whatever the test sends, records the rest."""

    def __init__(self, name: str, context: rclpy.Context) -> None:
        self.node = rclpy.create_node(name, context=context)
        self.ex = SingleThreadedExecutor(context=context)
        self.ex.add_node(self.node)
        n = self.node
        self.skills: list[skill_msg.Skill] = []
        self.actions: list[action_msg.Action] = []
        self.states: list[state_msg.State] = []
        self.metrics: list[dict] = []
        self.permits: list[int] = []
        self.on_state: Callable[[state_msg.State], None] | None = None
        self.pub = {
            "state": n.create_publisher(JointState, topics.STATE, qos.STATE),
            "action": n.create_publisher(JointState, topics.ACTION, qos.ACTION),
            "skill": n.create_publisher(JointState, topics.SKILL, qos.SKILL),
            "env_spec": n.create_publisher(String, topics.ENV_SPEC, qos.ENV_SPEC),
            "hl": n.create_publisher(UInt8MultiArray, topics.policy_weights("hl"), qos.POLICY_WEIGHTS),
            "ll": n.create_publisher(UInt8MultiArray, topics.policy_weights("ll"), qos.POLICY_WEIGHTS),
        }
        n.create_subscription(JointState, topics.METRICS, lambda m: self.metrics.append(metrics_msg.decode(m).values),
                              qos.METRICS)
        n.create_subscription(UInt64, topics.STEP_PERMIT, lambda m: self.permits.append(permit_msg.decode(m).up_to_tick),
                              qos.STEP_PERMIT)

    def listen(self, *kinds: str, deep: bool = False) -> None:
        """Subscribe to the outputs under test ('skill', 'action', 'state'). ``deep``: with the observer's
        reader queue (qos.OBSERVER) instead of the contract's depth 16, for a test that must see every
        message: the peer is outside the lockstep, and under load its callbacks can fall more than 16 ticks
        behind the graph. (Not the default: tests that count what arrives after an event, e.g. a kill,
        drain a bounded backlog first.)"""
        n = self.node

        def profile(contract):
            return qos.OBSERVER if deep else contract

        if "skill" in kinds:
            n.create_subscription(JointState, topics.SKILL, lambda m: self.skills.append(skill_msg.decode(m)),
                                  profile(qos.SKILL))
        if "action" in kinds:
            n.create_subscription(JointState, topics.ACTION, lambda m: self.actions.append(action_msg.decode(m)),
                                  profile(qos.ACTION))
        if "state" in kinds:
            n.create_subscription(JointState, topics.STATE, self._state_cb, profile(qos.STATE))

    def _state_cb(self, m) -> None:
        s = state_msg.decode(m)
        self.states.append(s)
        if self.on_state is not None:
            self.on_state(s)

    def send_spec(self, spec, dt: float = 0.01) -> None:
        self.pub["env_spec"].publish(env_spec_msg.encode(spec, dt))

    def send_state(self, spec, tick: int, episode: int, step: int, obs, reward=0.0, terminated=False,
                   truncated=False, seed=None, action_tick: int | None = None) -> None:
        """A state as a lockstep sim sends it; ``action_tick`` defaults to "the previous tick's action was
        applied" (-1 at step 0)."""
        if action_tick is None:
            action_tick = tick - 1 if step > 0 else -1
        self.pub["state"].publish(state_msg.encode(tick, episode, step, obs, spec.obs_labels, reward, terminated,
                                                   truncated, seed, tick * 10_000_000, action_tick))

    def latest(self, label: str, default: float = -1.0) -> float:
        return next((m[label] for m in reversed(self.metrics) if label in m), default)

    def spin_until(self, cond: Callable[[], bool], timeout: float, what: str, child: Child | None = None) -> None:
        spin_until(self.ex, cond, timeout, what, child)

    def spin_for_messages(self, n: int = 20) -> None:
        """Process whatever is already queued (bounded: at most n executor turns of 10 ms)."""
        for _ in range(n):
            self.ex.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        self.ex.shutdown(timeout_sec=0.0)
        self.node.destroy_node()


def wait_matched(peer: Peer, pub_key: str, n: int, child: Child, timeout: float = 60.0) -> None:
    pub = peer.pub[pub_key]
    peer.spin_until(lambda: pub.get_subscription_count() >= n, timeout, f"{n} subscriber(s) on {pub.topic_name}",
                    child)
