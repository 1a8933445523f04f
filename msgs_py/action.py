"""``action`` topic (ll_policy -> sim_bridge, trainer): the action chosen for one tick.

Wire type sensor_msgs/JointState, layout tag ``skill_critic_ros.action/1``::

    name     = [tick, episode, a_0, ..., a_{A-1}]
    position = [ t,    e,      <action values...>]
    header.stamp = the stamp of the state acted on

``tick``/``episode`` name the state the action answers; sim_bridge applies an action only to that tick
(lockstep) and drops others as stale. Values are the env's action (sim_bridge clips to the action bounds).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from msgs_py._labelled import (
    DecodeError,
    check_int,
    check_labels,
    finite_payload,
    float_payload,
    get_int,
    indexed_labels,
    pack,
    stamp_to_ns,
    unpack,
)

KIND = "action"
LAYOUT = "skill_critic_ros.action/1"
HEADER = ("tick", "episode")
PREFIX = "a"
_NH = len(HEADER)


@dataclass(frozen=True)
class Action:
    tick: int
    episode: int
    action: np.ndarray  # float32 (act_dim,)
    stamp_ns: int = 0


def encode(tick: int, episode: int, action, stamp_ns: int = 0):
    a = float_payload(KIND, "action", action)
    values = np.empty(_NH + a.shape[0], np.float64)
    values[0] = check_int(KIND, "tick", tick)
    values[1] = check_int(KIND, "episode", episode)
    values[_NH:] = a
    return pack(LAYOUT, stamp_ns, [*HEADER, *indexed_labels(PREFIX, a.shape[0])], values)


def decode(msg, act_dim: int | None = None) -> Action:
    """Validate and decode; with ``act_dim`` the action must have exactly that many values."""
    names, v = unpack(msg, KIND, LAYOUT, HEADER)
    n = len(names) - _NH if act_dim is None else act_dim
    check_labels(KIND, names, _NH, indexed_labels(PREFIX, n))
    tick = get_int(KIND, "tick", v[0])
    episode = get_int(KIND, "episode", v[1])
    return Action(tick, episode, finite_payload(KIND, names, v, _NH), stamp_to_ns(msg.header.stamp))


__all__ = ["Action", "encode", "decode", "LAYOUT", "HEADER", "DecodeError"]
