"""``state`` topic (sim_bridge -> everyone): the observation at one tick and the transition that led to it.

Wire type sensor_msgs/JointState, layout tag ``skill_critic_ros.state/2``::

    name     = [tick, episode, step, seed, reward, terminated, truncated, action_tick, <obs labels...>]
    position = [ t,    e,       k,    s,    r,      0|1,        0|1,       a,           <obs values...>]
    header.stamp = simulated time of the tick (tick * dt, the same value /clock carries)

- ``tick``: global counter, +1 per published state, never reset (so /clock is monotonic).
- ``episode``: episode counter (0 for the first); ``step``: index of this state inside its episode
  (0 right after a reset).
- ``seed``: seed of the reset that started this episode, -1 if it was not seeded.
- ``reward``, ``terminated``, ``truncated``: of the transition (step - 1) -> step; 0/false at step 0.
  A state with terminated or truncated set is terminal: nobody acts on it; the next state is step 0 of
  the next episode.
- ``action_tick``: the tick whose ``action`` the simulation applied in the step (step - 1) -> step: the
  previous tick when that state's own action arrived in time, an older tick when a free-running
  simulation still held an older action, -1 when it applied its safe action (and at step 0). The trainer
  keeps a transition only if the action it joins is the one applied (docs/TOPICS.md).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from msgs_py._labelled import (
    DecodeError,
    check_int,
    check_labels,
    check_unique_labels,
    finite_payload,
    float_payload,
    get_finite,
    get_flag,
    get_int,
    pack,
    stamp_to_ns,
    unpack,
)

KIND = "state"
LAYOUT = "skill_critic_ros.state/2"
HEADER = ("tick", "episode", "step", "seed", "reward", "terminated", "truncated", "action_tick")
_NH = len(HEADER)


@dataclass(frozen=True)
class State:
    tick: int
    episode: int
    step: int
    seed: int | None
    reward: float
    terminated: bool
    truncated: bool
    obs: np.ndarray  # float32 (obs_dim,)
    obs_labels: tuple[str, ...]
    stamp_ns: int = 0
    action_tick: int = -1  # tick of the action applied in the step into this state; -1: the safe action

    @property
    def done(self) -> bool:
        """Terminal state: the episode ended (by termination or time limit) with this state."""
        return self.terminated or self.truncated


def encode(tick: int, episode: int, step: int, obs, obs_labels: Sequence[str], reward: float = 0.0,
           terminated: bool = False, truncated: bool = False, seed: int | None = None,
           stamp_ns: int = 0, action_tick: int = -1):
    """Build the JointState of one tick. Raises ValueError on values the contract cannot carry.
    ``action_tick``: the tick of the action applied in the step into this state (-1: the safe action)."""
    obs64 = float_payload(KIND, "obs", obs, len(obs_labels))
    values = np.empty(_NH + obs64.shape[0], np.float64)
    values[0] = check_int(KIND, "tick", tick)
    values[1] = check_int(KIND, "episode", episode)
    values[2] = check_int(KIND, "step", step)
    values[3] = -1 if seed is None else check_int(KIND, "seed", seed)
    values[4] = float_payload(KIND, "reward", [reward])[0]
    values[5] = 1.0 if terminated else 0.0
    values[6] = 1.0 if truncated else 0.0
    values[7] = _check_action_tick(tick, step, check_int(KIND, "action_tick", action_tick, low=-1), ValueError)
    values[_NH:] = obs64
    return pack(LAYOUT, stamp_ns, [*HEADER, *obs_labels], values)


def decode(msg, obs_labels: Sequence[str] | None = None) -> State:
    """Validate and decode; with ``obs_labels`` the observation layout must match it exactly."""
    names, v = unpack(msg, KIND, LAYOUT, HEADER)
    if obs_labels is not None:
        if names[_NH:] != list(obs_labels):
            check_labels(KIND, names, _NH, obs_labels)  # raises, naming the first differing label
    else:
        check_unique_labels(KIND, names, _NH)
    tick = get_int(KIND, "tick", v[0])
    episode = get_int(KIND, "episode", v[1])
    step = get_int(KIND, "step", v[2])
    seed = get_int(KIND, "seed", v[3], low=-1)
    reward = get_finite(KIND, "reward", v[4])
    terminated = get_flag(KIND, "terminated", v[5])
    truncated = get_flag(KIND, "truncated", v[6])
    if step == 0 and (terminated or truncated):
        raise DecodeError(f"{KIND}.step = 0 with terminated/truncated set: an episode has at least one step")
    action_tick = _check_action_tick(tick, step, get_int(KIND, "action_tick", v[7], low=-1), DecodeError)
    obs = finite_payload(KIND, names, v, _NH)
    labels = tuple(obs_labels) if obs_labels is not None else tuple(names[_NH:])
    return State(tick, episode, step, None if seed < 0 else seed, reward, terminated, truncated, obs, labels,
                 stamp_to_ns(msg.header.stamp), action_tick)


def _check_action_tick(tick: int, step: int, action_tick: int, error: type[Exception]) -> int:
    """An applied action answers an earlier tick of the episode: -1 <= action_tick < tick, and -1 at step 0."""
    if action_tick >= tick:
        raise error(f"{KIND}.action_tick = {action_tick}: must name an earlier tick than {tick} (or be -1)")
    if step == 0 and action_tick != -1:
        raise error(f"{KIND}.action_tick = {action_tick} at step 0: no action leads to an episode's first state")
    return action_tick


__all__ = ["State", "encode", "decode", "LAYOUT", "HEADER", "DecodeError"]
