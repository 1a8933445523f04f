"""Turning environment ticks into low-MDP and high-MDP transitions -- the ONE place this logic lives.

Both the in-process runner and the trainer node (which joins ROS messages by tick) feed a
``TransitionAssembler`` one tick at a time, so both store identical data.

A tick is what happened at one environment step t:
    (s_t, z_t, k_t, a_t, r_t, s_t+1, terminated, truncated)
where k_t is the time index the LL policy ACTED ON (k_t = t mod H inside an episode, paper Sec.
III-B1). From it the assembler emits

* one LL transition every tick (low-MDP, Table I): (s, z, k, a, r, s', terminated) with the acted k --
  not (k+1) mod H (NOTES defect 1), and every tick including k = 0 (defect 2). The Q^a target derives
  beta(s') = [k == H-1] from this k (targets.py);
* one HL transition when a skill ends (k == H-1) or the episode ends (high-MDP, Table I):
  (s_t, z_t, r~_H = sum of the skill's rewards (eq. hstepreward), s_t+len, terminated, len).
  A skill cut short by the end of an episode is stored with its true length and the sum of the rewards
  it collected; the HL target discounts it by gamma_z once like every other HL step.

Termination and truncation: ``terminated`` (the MDP ended, no bootstrap) is stored; ``truncated`` (a
time limit, NOTES defect 3) only closes the episode -- the targets bootstrap through it.

Sequence checks: ticks of one skill must have consecutive k, the same z and chained observations.
``strict=True`` (the runner) raises ``TransitionSequenceError`` on a violation -- a bug upstream.
``strict=False`` (the trainer node, where a tick may be lost in transport) drops only the broken HL
transition, counts it in ``hl_dropped`` and carries on; every LL transition is self-contained and is
always emitted.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch


class TransitionSequenceError(ValueError):
    """Ticks do not form a valid skill sequence (k jumps, z changes inside a skill, obs not chained)."""


class LLTransition(NamedTuple):
    """One low-MDP step (s, z, k, a, r, s', terminated); k is the time index the LL policy acted on."""

    obs: np.ndarray  # (D,) float32
    z: np.ndarray  # (nz,) float32 (empty for flat algorithms)
    k: int
    action: np.ndarray  # (A,) float32
    reward: float
    next_obs: np.ndarray  # (D,) float32
    terminated: bool


class HLTransition(NamedTuple):
    """One high-MDP step (s_t, z_t, r~_H, s_t+len, terminated, len)."""

    obs: np.ndarray
    z: np.ndarray
    reward: float  # sum of the rewards collected while executing z (eq. hstepreward)
    next_obs: np.ndarray
    terminated: bool
    length: int  # H, or fewer when the episode ended inside the skill


def _f32(x) -> np.ndarray:
    return np.array(x, dtype=np.float32)  # a copy: callers may reuse their buffers


class TransitionAssembler:
    """Assembles LL and HL transitions from ticks; see the module docstring.

    Args:
        H: skill horizon (number of LL steps per skill). Flat algorithms use ``hierarchical=False``.
        hierarchical: emit HL transitions (False for flat SAC: every tick has k = 0 and no skill).
        strict: raise on a broken tick sequence (True) or drop the affected HL transition (False).
    """

    def __init__(self, H: int, hierarchical: bool = True, strict: bool = True):
        if H < 1:
            raise ValueError(f"skill horizon H must be >= 1, got {H}")
        self.H = int(H)
        self.hierarchical = bool(hierarchical)
        self.strict = bool(strict)
        self.ll_emitted = 0
        self.hl_emitted = 0
        self.hl_dropped = 0
        self._skill: dict | None = None  # the skill in progress
        self._orphan = False  # non-strict: rest of a broken skill, ignored until the next k = 0

    # ------------------------------------------------------------------ main entry point
    def add_tick(
        self,
        obs: np.ndarray,
        z: np.ndarray,
        k: int,
        action: np.ndarray,
        reward: float,
        next_obs: np.ndarray,
        terminated: bool,
        truncated: bool,
    ) -> tuple[LLTransition, HLTransition | None]:
        """Process one tick; returns its LL transition and the HL transition it completes (or None)."""
        k = int(k)
        if not 0 <= k < self.H or (not self.hierarchical and k != 0):
            raise TransitionSequenceError(f"time index k = {k} outside [0, {self.H if self.hierarchical else 1})")
        reward = float(reward)
        if not np.isfinite(reward):
            raise TransitionSequenceError(f"non-finite reward {reward}")
        ll = LLTransition(_f32(obs), _f32(z), k, _f32(action), reward, _f32(next_obs), bool(terminated))
        self.ll_emitted += 1
        if not self.hierarchical:
            return ll, None

        self._track_skill(ll)
        hl = None
        episode_over = bool(terminated) or bool(truncated)
        skill = self._skill
        if skill is not None and (k == self.H - 1 or episode_over):
            hl = HLTransition(
                skill["obs"], skill["z"], skill["reward"], ll.next_obs, bool(terminated), skill["length"]
            )
            self.hl_emitted += 1
            self._skill = None
        if episode_over:
            self._skill = None
            self._orphan = False
        return ll, hl

    def reset(self) -> None:
        """Forget the skill in progress (an episode was abandoned without a terminal tick)."""
        if self._skill is not None:
            self.hl_dropped += 1
        self._skill = None
        self._orphan = False

    # ------------------------------------------------------------------ sequence bookkeeping
    def _track_skill(self, ll: LLTransition) -> None:
        skill = self._skill
        if ll.k == 0:
            if skill is not None:  # the previous skill never reached k = H-1 nor an episode end
                self._broken("a new skill started (k = 0) before the previous one ended", ll)
            self._skill = {"obs": ll.obs, "z": ll.z, "reward": ll.reward, "length": 1, "k": 0, "last": ll.next_obs}
            self._orphan = False
            return
        if skill is None:
            if self._orphan:
                return  # already counted when this skill broke
            self._broken(f"tick with k = {ll.k} but no skill in progress (its k = 0 tick is missing)", ll)
            return
        problem = None
        if ll.k != skill["k"] + 1:
            problem = f"k jumped from {skill['k']} to {ll.k}"
        elif not np.array_equal(ll.z, skill["z"]):
            problem = f"z changed inside a skill at k = {ll.k}"
        elif not np.array_equal(ll.obs, skill["last"]):
            problem = f"obs at k = {ll.k} is not the previous tick's next_obs"
        if problem is not None:
            self._skill = None
            self._broken(problem, ll)
            return
        skill["reward"] += ll.reward
        skill["length"] += 1
        skill["k"] = ll.k
        skill["last"] = ll.next_obs

    def _broken(self, problem: str, ll: LLTransition) -> None:
        if self.strict:
            raise TransitionSequenceError(f"broken skill sequence: {problem}")
        self.hl_dropped += 1
        self._skill = None
        self._orphan = True

    # ------------------------------------------------------------------ checkpointing
    def state_dict(self) -> dict:
        """The skill in progress and the counters, as weights-only types (for exact resume)."""
        skill = None
        if self._skill is not None:
            s = self._skill
            skill = {
                "obs": torch.from_numpy(s["obs"].copy()),
                "z": torch.from_numpy(s["z"].copy()),
                "reward": float(s["reward"]),
                "length": int(s["length"]),
                "k": int(s["k"]),
                "last": torch.from_numpy(s["last"].copy()),
            }
        return {
            "H": self.H,
            "hierarchical": self.hierarchical,
            "counts": [self.ll_emitted, self.hl_emitted, self.hl_dropped],
            "skill": skill,
            "orphan": self._orphan,
        }

    def load_state_dict(self, state: dict) -> None:
        if state["H"] != self.H or state["hierarchical"] != self.hierarchical:
            raise ValueError(
                f"assembler state for H={state['H']}, hierarchical={state['hierarchical']} "
                f"does not fit H={self.H}, hierarchical={self.hierarchical}"
            )
        self.ll_emitted, self.hl_emitted, self.hl_dropped = (int(c) for c in state["counts"])
        s = state["skill"]
        self._orphan = bool(state["orphan"])
        self._skill = None
        if s is not None:
            self._skill = {
                "obs": s["obs"].numpy().copy(),
                "z": s["z"].numpy().copy(),
                "reward": float(s["reward"]),
                "length": int(s["length"]),
                "k": int(s["k"]),
                "last": s["last"].numpy().copy(),
            }
