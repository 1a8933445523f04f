"""ll_policy node: the low-level policy pi_a(a | s, z, k), i.e. the only node that answers sim_bridge.

On every non-terminal ``state`` (tick t, episode e, k = step mod H) it publishes one action
a ~ pi_a(.|s, z, k) (``Agent.act``) on ``action`` with tick t and episode e. ``z`` is the current skill
from ``skill``; the node never acts on a skill older than the current one: the skill for t must be of
episode e and start at tick t - k. If it has not arrived yet, ``mode: lockstep`` keeps the state pending
until it does (exact; sim_bridge waits for the action meanwhile) and ``mode: free_run`` acts at once with
the held skill (counted as ``held_skill``). Skills older than the held one are dropped as stale, a state
older than the held skill as well.

Flat algorithms (sac, bc_sac) run without skill_selector: H = 1, nz = 0, k = 0 on every tick and no
``skill`` subscription. LL weights come from ``policy_weights/ll`` (the trainer's, with ``valid_until``)
and/or ``checkpoint``; they include the ``ll_finetune`` flag that ends the HL warm-up.
"""
from __future__ import annotations

import sys
from typing import Sequence

import numpy as np
from sensor_msgs.msg import JointState

from msgs_py import action as action_msg
from msgs_py import qos, topics
from msgs_py import skill as skill_msg
from msgs_py import state as state_msg
from skill_critic_ros.config import Param
from skill_critic_ros.nodes.common import format_help, run_node
from skill_critic_ros.nodes.policy_common import COMMON_SCHEMA, MISMATCHED, STALE, PolicyNode

NODE_NAME = "ll_policy"
SCHEMA: tuple[Param, ...] = COMMON_SCHEMA + (
    Param("log_sigma_a", float, "initial log std of the skill_critic LL policy (the trainer's value)", -10.0, 2.0),
    Param("actor_hidden", list, "hidden widths of the flat SAC actor and the ReSkill residual (the trainer's)"),
    Param("reskill_residual_weight", float, "ReSkill: a = clip(decoder + w * residual) (the trainer's)", 0.0, 2.0),
)


class LLPolicyNode(PolicyNode):
    POLICY = "ll"
    OUTPUT = topics.ACTION
    COUNTERS = ("actions_published", "skills", "waits/skill", "held_skill", "no_skill")

    def __init__(self, argv: Sequence[str]) -> None:
        super().__init__(NODE_NAME, SCHEMA, argv)

    def create_inputs(self) -> None:
        self._skill: skill_msg.Skill | None = None  # the current (newest) skill
        self._no_z = np.zeros(0, np.float32)
        if not self.agent.hierarchical:
            return
        self._skill_topic = self.resolve_topic_name(topics.SKILL)
        nz = self.agent.nz
        self.create_subscription(JointState, topics.SKILL, self.drops.guard(
            self._skill_topic, lambda m: skill_msg.decode(m, nz), self._on_skill), qos.SKILL)
        self.drops.declare(self._skill_topic, ("malformed", STALE, MISMATCHED))

    def _on_skill(self, sk: skill_msg.Skill) -> None:
        if sk.horizon != self.H:
            self.drops.drop(self._skill_topic, MISMATCHED, f"skill at tick {sk.tick} has horizon {sk.horizon}, "
                            f"this policy's skills last H = {self.H}")
            return
        cur = self._skill
        if cur is not None and (sk.episode, sk.tick) <= (cur.episode, cur.tick):
            self.drops.drop(self._skill_topic, STALE, f"skill of tick {sk.tick} (episode {sk.episode}) is not newer "
                            f"than the held one of tick {cur.tick} (episode {cur.episode})")
            return
        self._skill = sk
        self.counts["skills"] += 1
        self.retry_pending()

    def answer(self, s: state_msg.State) -> bool:
        if s.done:
            return True  # nobody acts on a terminal state
        k = s.step % self.H
        z = self._no_z
        if self.agent.hierarchical:
            cur, need = self._skill, (s.episode, s.tick - k)
            have = None if cur is None else (cur.episode, cur.tick)
            if have is not None and have > need:
                self.drops.drop(self.state_topic, STALE, f"tick {s.tick} needs the skill of tick {need[1]}, the held "
                                f"skill is newer (tick {have[1]}, episode {have[0]})")
                return True
            if have != need:  # its skill has not arrived (yet)
                if self.lockstep:
                    self.wait_on(s, "skill")
                    return False
                if cur is None:
                    self.counts["no_skill"] += 1
                    return True
                self.counts["held_skill"] += 1
            z = cur.z
        ready = self.weights_ready(s)
        if ready is None:
            return True
        if not ready:
            return False
        a = self.agent.act(s.obs, z, k, deterministic=self.params["deterministic"])
        self.publish(action_msg.encode(s.tick, s.episode, a, s.stamp_ns))
        self.counts["actions_published"] += 1
        return True


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ll_policy`` executable."""
    return run_node(LLPolicyNode, argv, prog=NODE_NAME,
                    help_text=lambda: format_help(NODE_NAME, NODE_NAME, SCHEMA, __doc__))


if __name__ == "__main__":
    sys.exit(main())
