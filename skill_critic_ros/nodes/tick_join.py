"""Joining the graph's messages into environment steps, in tick order (ROS-free; used by the trainer node).

A transition of the low-MDP is ``state(t)``, ``action(t)``, ``state(t+1)`` with ``state(t+1).step > 0``
(docs/TOPICS.md), plus, for hierarchical algorithms, the skill acted on at t: the ``skill`` message of
episode e that starts at tick t - k, k = step mod H. The pieces come from three publishers over three
topics, so they arrive in any order; :class:`TickJoiner` buffers them by tick and emits one event per
state, strictly in tick order:

- :class:`Start`: the first state seen, or the first one after lost states (no transition into it);
- :class:`Step`: an env step prev -> state. ``missing`` names the piece that never came ('action' or
  'skill'), or is 'applied' when the simulation did not apply prev's own action (``state.action_tick``
  names another tick: its safe action after a timeout, or an older action a free-running simulation
  still held). Such a step is reported (the env step happened) but carries no transition -- a piece is
  never joined with another tick's or episode's piece, nor with a step it did not drive;
- :class:`NewEpisode`: ``state`` is step 0 of a new episode; ``abandoned`` if prev was not terminal (an
  external reset), so the skill in progress must be discarded.

Each topic has one publisher and delivers its messages in order, so a state, action or skill that is not
here while a later one of its kind is has been lost (a KEEP_LAST queue overflowed, or it was sent before
this node subscribed) and is never waited for. Otherwise a missing piece is declared missing after the
head of the queue has waited ``join_timeout`` seconds for it (measured across :meth:`TickJoiner.pop`
calls, so time spent elsewhere, e.g. evaluating, never counts). Pieces that can never be used (an action
for a terminal or abandoned state, a skill no tick refers to) are counted as unmatched when the cursor
passes them.

A gap in the states, of any size (the trainer fell behind a free-running simulation, stalled, or was
restarted), is a resync: the first state after it is a :class:`Start` with the number of states lost,
counted in ``lost_states``. The simulation's tick is authoritative, so a state is never refused for being
far ahead; only actions and skills more than ``max_ahead`` ticks beyond the newest state are (they answer
states that do not exist yet).
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any

OK, STALE, DUPLICATE, MISMATCHED = "ok", "stale", "duplicate", "mismatched"


@dataclass(frozen=True)
class Start:
    state: Any
    lost: int = 0  # states that never arrived before this one


@dataclass(frozen=True)
class Step:
    prev: Any
    state: Any
    k: int                # time index the LL acted on at prev (prev.step mod H)
    action: Any | None    # None when missing
    skill: Any | None     # None when missing or for flat algorithms
    missing: str | None   # 'action', 'skill', 'applied' (prev's action was not the one applied) or None


@dataclass(frozen=True)
class NewEpisode:
    prev: Any
    state: Any
    abandoned: bool


class TickJoiner:
    """Buffers states, actions and skills by tick and emits events in tick order (module docstring).

    Args:
        H: skill horizon (1 for flat algorithms).
        hierarchical: whether steps need a skill.
        join_timeout: seconds the head of the queue waits for a missing piece (or state) before giving up.
        max_ahead: actions and skills more than this many ticks beyond the newest state are refused
            (``mismatched``): with the trainer's step gate nothing legitimate is that far ahead, and the
            buffers stay bounded. States are never refused for it (a gap is a resync, module docstring).
    """

    def __init__(self, H: int, hierarchical: bool, join_timeout: float, max_ahead: int = 64) -> None:
        self.H, self.hierarchical = int(H), bool(hierarchical)
        self.join_timeout, self.max_ahead = float(join_timeout), int(max_ahead)
        self.cursor: Any | None = None  # the last state emitted
        self._states: dict[int, Any] = {}
        self._actions: dict[int, Any] = {}
        self._skills: dict[int, Any] = {}
        self._used_skills: set[int] = set()
        self._newest = -1  # newest state tick seen
        self._waiting: tuple[int, float] | None = None  # (head tick, time it started waiting)
        self.counts: Counter[str] = Counter({k: 0 for k in (
            "missing_action", "missing_skill", "lost_states", "inconsistent_states", "unmatched_action",
            "unmatched_skill", "action_not_applied")})

    # ---------------------------------------------------------------------------------- input ---
    def _ahead(self, tick: int) -> bool:
        return self.cursor is not None and tick > max(self._newest, self.cursor.tick) + self.max_ahead

    def add_state(self, s) -> str:
        if self.cursor is not None and s.tick <= self.cursor.tick:
            return STALE
        if s.tick in self._states:
            return DUPLICATE
        self._states[s.tick] = s
        self._newest = max(self._newest, s.tick)
        return OK

    def add_action(self, a) -> str:
        if self.cursor is not None and a.tick < self.cursor.tick:
            return STALE  # its step has been decided already
        if a.tick in self._actions:
            return DUPLICATE  # the first one counts, as in sim_bridge
        if self._ahead(a.tick):
            return MISMATCHED
        self._actions[a.tick] = a
        return OK

    def add_skill(self, sk) -> str:
        if sk.horizon != self.H or not self.hierarchical:
            return MISMATCHED
        if self.cursor is not None and sk.tick + self.H - 1 < self.cursor.tick:
            return STALE  # every tick it could serve has been decided
        if sk.tick in self._skills:
            return DUPLICATE
        if self._ahead(sk.tick):
            return MISMATCHED
        self._skills[sk.tick] = sk
        return OK

    # --------------------------------------------------------------------------------- output ---
    def _given_up(self, tick: int, now: float, overtaken: bool) -> bool:
        """Is the piece the head waits for (at ``tick``) lost? Yes if ``overtaken`` (a later one of its kind
        arrived: it never will) or once the head has waited ``join_timeout``. Starts the clock."""
        if self._waiting is None or self._waiting[0] != tick:
            self._waiting = (tick, now)
        return overtaken or now - self._waiting[1] >= self.join_timeout

    def pop(self, now: float, limit: int | None = None) -> list:
        """Events that are decided now, in tick order (at most ``limit``)."""
        out: list = []
        while limit is None or len(out) < limit:
            ev = self._next_event(now)
            if ev is None:
                break
            out.append(ev)
            self.cursor = ev.state
            del self._states[ev.state.tick]
            self._waiting = None
            self._prune()
        return out

    def _next_event(self, now: float):
        cur = self.cursor
        if cur is None:
            return Start(self._states[min(self._states)]) if self._states else None
        nxt = self._states.get(cur.tick + 1)
        if nxt is None:
            if not self._states:
                return None
            later = min(self._states)  # a later state arrived: the ones in between are lost (resync)
            lost = later - cur.tick - 1
            self.counts["lost_states"] += lost
            return Start(self._states[later], lost)
        if nxt.step == 0:
            return NewEpisode(cur, nxt, abandoned=not cur.done)
        if nxt.episode != cur.episode or nxt.step != cur.step + 1 or cur.done:
            # not a successor of cur (only a broken simulation sends this): no transition into it
            self.counts["inconsistent_states"] += 1
            return Start(nxt)
        k = cur.step % self.H
        skill = None
        if self.hierarchical:
            skill = self._skills.get(cur.tick - k)
            if skill is not None and skill.episode != cur.episode:
                skill = None
        if nxt.action_tick != cur.tick:  # the step was driven by the safe action or an older held one
            self.counts["action_not_applied"] += 1
            self._actions.pop(cur.tick, None)  # prev's own action, if it came: it did not make this step
            if skill is not None:
                self._used_skills.add(skill.tick)  # the LL acted on it at prev all the same
            return Step(cur, nxt, k, None, None, "applied")
        action = self._actions.get(cur.tick)
        if action is not None and action.episode != cur.episode:
            action = None  # answers another episode's state with the same tick: never joined
        missing = "action" if action is None else ("skill" if self.hierarchical and skill is None else None)
        if missing is not None:
            pieces, tick = (self._actions, cur.tick) if missing == "action" else (self._skills, cur.tick - k)
            if not self._given_up(cur.tick, now, overtaken=any(x > tick for x in pieces)):
                return None  # wait for the piece
            self.counts[f"missing_{missing}"] += 1
        if action is not None:
            del self._actions[cur.tick]
        if skill is not None:
            self._used_skills.add(skill.tick)
        return Step(cur, nxt, k, action, skill, missing)

    def _prune(self) -> None:
        """Forget pieces no future step can use (counting those that were never used)."""
        t = self.cursor.tick
        for tick in [x for x in self._actions if x < t]:
            del self._actions[tick]
            self.counts["unmatched_action"] += 1
        for tick in [x for x in self._skills if x + self.H - 1 < t or self._skills[x].episode < self.cursor.episode]:
            if tick not in self._used_skills:
                self.counts["unmatched_skill"] += 1
            self._used_skills.discard(tick)
            del self._skills[tick]

    @property
    def waiting(self) -> tuple[int, float] | None:
        """(tick, since when) the head waits for a missing piece or state; None if nothing is missing."""
        return self._waiting

    @property
    def buffered(self) -> int:
        return len(self._states) + len(self._actions) + len(self._skills)
