"""skill_selector node: the high-level policy pi_z(z | s) of the hierarchical algorithms.

On every non-terminal ``state`` at a skill boundary (k = step mod H == 0) it samples z ~ pi_z(.|s) with
``Agent.select_skill`` and publishes it on ``skill`` for that tick and episode, with horizon H; between
boundaries it publishes nothing. ``deterministic: true`` selects the mean skill (evaluation).

HL weights come from ``policy_weights/hl`` (the trainer's, latched and versioned; ``valid_until`` says
up to which state they may act, see ``policy_common``) and/or, for inference without a trainer, from
``checkpoint`` (a trainer/runner checkpoint, or a Stage 1 checkpoint = the skill prior).

Flat algorithms (sac, bc_sac) have no high level: the graph then runs without this node and ll_policy
acts with nz = 0 on every tick; started with such an ``algo`` this node refuses to start (exit 2).
"""
from __future__ import annotations

import sys
from typing import Sequence

from msgs_py import skill as skill_msg
from msgs_py import state as state_msg
from msgs_py import topics
from skill_critic_ros.config import ParamError
from skill_critic_ros.core.algo import HIERARCHICAL
from skill_critic_ros.nodes.common import format_help, run_node
from skill_critic_ros.nodes.policy_common import COMMON_SCHEMA, PolicyNode

NODE_NAME = "skill_selector"
SCHEMA = COMMON_SCHEMA


class SkillSelector(PolicyNode):
    POLICY = "hl"
    OUTPUT = topics.SKILL
    COUNTERS = ("skills_published",)

    def __init__(self, argv: Sequence[str]) -> None:
        super().__init__(NODE_NAME, SCHEMA, argv)

    def check_params(self) -> None:
        algo = self.params["algo"]
        if algo not in HIERARCHICAL:
            raise ParamError(f"parameter '{NODE_NAME}.algo' = {algo!r}: a flat algorithm has no high level; run "
                             f"the graph without skill_selector (ll_policy acts with nz = 0); allowed "
                             f"{', '.join(HIERARCHICAL)}")

    def answer(self, s: state_msg.State) -> bool:
        if s.done or s.step % self.H != 0:
            return True  # terminal state, or inside a skill: nothing to select
        ready = self.weights_ready(s)
        if ready is None:
            return True
        if not ready:
            return False
        z = self.agent.select_skill(s.obs, deterministic=self.params["deterministic"])
        self.publish(skill_msg.encode(s.tick, s.episode, self.H, z, s.stamp_ns))
        self.counts["skills_published"] += 1
        return True


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``skill_selector`` executable."""
    return run_node(SkillSelector, argv, prog=NODE_NAME,
                    help_text=lambda: format_help(NODE_NAME, NODE_NAME, SCHEMA, __doc__))


if __name__ == "__main__":
    sys.exit(main())
