"""ROS-free stepping logic of the sim_bridge node: ticks, episodes, lockstep and free-running schedules.

The node is a thin adapter: it feeds decoded messages and timer events into :class:`Lockstep` or
:class:`FreeRun` and publishes the :class:`TickRecord` s they return. Keeping the protocol here makes it
testable without ROS and keeps the node free of bookkeeping.

Tick protocol (docs/TOPICS.md): every published state has a new ``tick`` (global, +1 each). A state
that ends an episode (terminated or truncated) is followed at once by the first state of the next
episode; nobody acts on a terminal state.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Callable

import numpy as np

from sim_bridge.env_api import Env


@dataclass(frozen=True)
class TickRecord:
    """One published state: observation after ``step`` steps of episode ``episode``."""

    tick: int
    episode: int
    step: int
    seed: int | None
    obs: np.ndarray
    reward: float
    terminated: bool
    truncated: bool
    action_tick: int = -1  # tick whose action was applied in the step into this state; -1: the safe action

    @property
    def done(self) -> bool:
        return self.terminated or self.truncated


class EpisodeRunner:
    """Global tick counter and episode counter around an Env (resets, steps, the safe action)."""

    def __init__(self, env: Env) -> None:
        self.env = env
        spec = env.spec
        self.safe_action = np.clip(np.zeros(spec.act_dim, np.float32), spec.act_low, spec.act_high)
        self.current: TickRecord | None = None  # the last published state
        self._episode = -1
        self._seed: int | None = None

    @property
    def next_tick(self) -> int:
        return 0 if self.current is None else self.current.tick + 1

    def reset(self, seed: int | None) -> TickRecord:
        obs, _info = self.env.reset(seed=seed)
        self._episode += 1
        self._seed = seed
        self.current = TickRecord(self.next_tick, self._episode, 0, seed, np.asarray(obs, np.float32),
                                  0.0, False, False)
        return self.current

    def step(self, action: np.ndarray, action_tick: int = -1) -> TickRecord:
        """One env step with ``action``, the action of tick ``action_tick`` (-1: the safe action)."""
        cur = self.current
        if cur is None or cur.done:
            raise RuntimeError("EpisodeRunner.step() needs a current, non-terminal state")
        obs, reward, terminated, truncated, _info = self.env.step(action)
        self.current = TickRecord(cur.tick + 1, cur.episode, cur.step + 1, self._seed,
                                  np.asarray(obs, np.float32), float(reward), bool(terminated),
                                  bool(truncated), int(action_tick))
        return self.current


# verdicts of an offered action
APPLIED, STALE, MISMATCHED, DUPLICATE = "applied", "stale", "mismatched", "duplicate"


class _Schedule:
    """Shared parts of both schedules: the runner, pending reset, clock gate, counters.

    ``episode_seeds`` (optional): episode index -> reset seed, used for every reset that has no explicit
    seed (the first one included), so each episode is reproducible on its own (sim_bridge
    ``episode_seeds: derived``); without it only the first reset uses ``initial_seed`` and later ones
    continue the env's random stream.
    """

    COUNTERS: tuple[str, ...] = ("episodes", "reset_requests")

    def __init__(self, runner: EpisodeRunner, initial_seed: int | None, gate: bool,
                 episode_seeds: Callable[[int], int] | None = None) -> None:
        self.runner = runner
        self.gate = gate
        self.permit = -1  # highest tick that may be published (gate only)
        self._announced = -1  # the last tick newly_held() reported
        self._initial_seed = initial_seed
        self._episode_seeds = episode_seeds
        self._reset_seed: int | None = None
        self._reset_pending = False
        self.counts: Counter[str] = Counter({k: 0 for k in self.COUNTERS})  # all reported from the start

    def request_reset(self, seed: int | None) -> None:
        """External reset: takes effect at the next tick (the current episode is abandoned)."""
        self._reset_seed, self._reset_pending = seed, True
        self.counts["reset_requests"] += 1

    def grant(self, up_to_tick: int) -> None:
        """Clock gate: allow publishing ticks up to ``up_to_tick`` (a high-water mark)."""
        self.permit = max(self.permit, up_to_tick)

    def gate_open(self) -> bool:
        return not self.gate or self.permit >= self.runner.next_tick

    def newly_held(self) -> int | None:
        """The tick the closed gate holds back, the first time it holds that tick; else None. The node
        announces it on ``step_request``, so a permit giver that starts late learns where to permit from."""
        if self.gate_open() or self.runner.next_tick == self._announced:
            return None
        self._announced = self.runner.next_tick
        return self._announced

    def _reset_or_none(self) -> TickRecord | None:
        """Reset if one is due (first start, external request, terminal state)."""
        cur = self.runner.current
        if cur is None:
            seed = self._reset_seed if self._reset_pending else self._initial_seed
        elif self._reset_pending:
            seed = self._reset_seed
        elif cur.done:
            seed = None  # natural episode end: the env's random stream continues
        else:
            return None
        explicit = self._reset_pending and self._reset_seed is not None  # a reset request naming its seed
        if self._episode_seeds is not None and not explicit:
            seed = self._episode_seeds(0 if cur is None else cur.episode + 1)
        self._reset_pending = False
        self.counts["episodes"] += 1
        return self.runner.reset(seed)


class Lockstep(_Schedule):
    """Lockstep: publish state t, wait for the action of tick t (bounded), step, publish state t+1.

    Call :meth:`advance` after every event (action, reset, permit, watchdog timer); it returns the states
    to publish, in order (none, one, or a terminal state plus the next episode's first state, ...).
    Counters: actions_applied (steps with a received action), action_timeouts (steps with the safe action).
    """

    COUNTERS = _Schedule.COUNTERS + ("actions_applied", "action_timeouts")

    def __init__(self, runner: EpisodeRunner, action_timeout: float, initial_seed: int | None = None,
                 gate: bool = False, episode_seeds: Callable[[int], int] | None = None) -> None:
        super().__init__(runner, initial_seed, gate, episode_seeds)
        if not action_timeout > 0:
            raise ValueError(f"action_timeout must be > 0, got {action_timeout}")
        self.action_timeout = float(action_timeout)
        self._action: np.ndarray | None = None
        self._wait_since = math.inf  # when the wait for the awaited action began (inf: none yet, or held by the gate)

    def offer_action(self, tick: int, episode: int, action: np.ndarray) -> str:
        """Accept the action of the awaited tick; classify any other one (the caller counts drops)."""
        cur = self.runner.current
        if cur is None or episode > cur.episode or (episode == cur.episode and tick > cur.tick):
            return MISMATCHED  # names a state that was never published
        if episode < cur.episode or tick < cur.tick or cur.done:
            return STALE  # answers an older state (or the terminal one) that is already past
        if self._action is not None:
            return DUPLICATE
        self._action = action
        return APPLIED

    def waiting_for_action(self) -> bool:
        cur = self.runner.current
        return cur is not None and not cur.done and self._action is None and not self._reset_pending

    def timed_out(self, now: float) -> bool:
        return self.waiting_for_action() and now - self._wait_since >= self.action_timeout

    def advance(self, now: float, may_start: bool = True) -> list[TickRecord]:
        out: list[TickRecord] = []
        if self.gate_open() and self._wait_since == math.inf and self.runner.current is not None:
            self._wait_since = now  # the gate opened: the held step's action wait starts now
        while self.gate_open():
            if self.runner.current is None and not may_start:
                break
            rec = self._reset_or_none()
            if rec is None:
                if self._action is not None:
                    action, self._action = self._action, None
                    action_tick = self.runner.current.tick  # the awaited state's own action
                    self.counts["actions_applied"] += 1
                elif now - self._wait_since >= self.action_timeout:
                    action, action_tick = self.runner.safe_action, -1
                    self.counts["action_timeouts"] += 1
                else:
                    break
                rec = self.runner.step(action, action_tick)
            self._action = None
            self._wait_since = now
            out.append(rec)
        if not self.gate_open():  # no timeout while the gate holds the step (its wait starts when it opens)
            self._wait_since = math.inf
        return out


class FreeRun(_Schedule):
    """Free-running: one step per timer tick with the latest action held (zeros until the first one).

    Counters: actions_applied (steps with a received action, held ones included), safe_actions (steps
    before the first action of an episode), gate_waits (timer periods skipped by the closed gate).
    """

    COUNTERS = _Schedule.COUNTERS + ("actions_applied", "safe_actions", "gate_waits")

    def __init__(self, runner: EpisodeRunner, initial_seed: int | None = None, gate: bool = False,
                 episode_seeds: Callable[[int], int] | None = None) -> None:
        super().__init__(runner, initial_seed, gate, episode_seeds)
        self._held = runner.safe_action
        self._held_tick = -1

    def offer_action(self, tick: int, episode: int, action: np.ndarray) -> str:
        cur = self.runner.current
        if cur is None or episode > cur.episode or (episode == cur.episode and tick > cur.tick):
            return MISMATCHED
        if episode < cur.episode or tick < self._held_tick:
            return STALE  # other episode, or overtaken by a newer action
        if tick == self._held_tick:
            return DUPLICATE
        self._held, self._held_tick = action, tick
        return APPLIED

    def tick(self) -> list[TickRecord]:
        """One timer period: publish at most one state (none while the gate is closed)."""
        if not self.gate_open():
            self.counts["gate_waits"] += 1
            return []
        rec = self._reset_or_none()
        if rec is not None:
            self._held, self._held_tick = self.runner.safe_action, -1
            return [rec]
        self.counts["actions_applied" if self._held_tick >= 0 else "safe_actions"] += 1
        return [self.runner.step(self._held, self._held_tick)]  # the held action may answer an older tick
