"""``skill`` topic (skill_selector -> ll_policy, trainer): the latent skill z chosen at a skill start.

Wire type sensor_msgs/JointState, layout tag ``skill_critic_ros.skill/1``::

    name     = [tick, episode, horizon, z_0, ..., z_{nz-1}]
    position = [ t,    e,       H,      <z values...>]
    header.stamp = the stamp of the state the skill was chosen from

One message per skill, published for the state at the skill's first tick ``tick``. The skill is acted on
for the ticks tick .. tick + horizon - 1 of the same episode (fewer if the episode ends first); inside it
the low level's time index is ``k = t - tick`` (:meth:`Skill.k_at`). Flat algorithms use nz = 0 (no z
values) and horizon 1. ``z`` is the squashed latent the decoder consumes.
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

KIND = "skill"
LAYOUT = "skill_critic_ros.skill/1"
HEADER = ("tick", "episode", "horizon")
PREFIX = "z"
_NH = len(HEADER)


@dataclass(frozen=True)
class Skill:
    tick: int       # first tick of the skill
    episode: int
    horizon: int    # H: number of ticks the skill lasts at most
    z: np.ndarray   # float32 (nz,)
    stamp_ns: int = 0

    def k_at(self, tick: int) -> int:
        """Time index inside the skill at ``tick`` (0 .. horizon-1); ValueError outside the skill."""
        k = tick - self.tick
        if not 0 <= k < self.horizon:
            raise ValueError(f"tick {tick} is outside the skill started at {self.tick} (horizon {self.horizon})")
        return k


def encode(tick: int, episode: int, horizon: int, z, stamp_ns: int = 0):
    zz = float_payload(KIND, "z", z)
    values = np.empty(_NH + zz.shape[0], np.float64)
    values[0] = check_int(KIND, "tick", tick)
    values[1] = check_int(KIND, "episode", episode)
    values[2] = check_int(KIND, "horizon", horizon, low=1)
    values[_NH:] = zz
    return pack(LAYOUT, stamp_ns, [*HEADER, *indexed_labels(PREFIX, zz.shape[0])], values)


def decode(msg, nz: int | None = None) -> Skill:
    """Validate and decode; with ``nz`` the latent must have exactly that many values."""
    names, v = unpack(msg, KIND, LAYOUT, HEADER)
    n = len(names) - _NH if nz is None else nz
    check_labels(KIND, names, _NH, indexed_labels(PREFIX, n))
    tick = get_int(KIND, "tick", v[0])
    episode = get_int(KIND, "episode", v[1])
    horizon = get_int(KIND, "horizon", v[2], low=1)
    return Skill(tick, episode, horizon, finite_payload(KIND, names, v, _NH), stamp_to_ns(msg.header.stamp))


__all__ = ["Skill", "encode", "decode", "LAYOUT", "HEADER", "DecodeError"]
