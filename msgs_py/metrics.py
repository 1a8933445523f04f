"""``metrics`` topic (trainer, sim_bridge -> anyone): labelled scalars.

Wire type sensor_msgs/JointState, layout tag ``skill_critic_ros.metrics/1``::

    name     = [<label>, ...]     e.g. train/hl_q_loss, sim/action_timeouts
    position = [<value>, ...]
    header.stamp = wall-clock time of the measurement

Labels are TensorBoard-style tags prefixed by their source (``sim/``, ``train/``, ``eval/``), unique and
non-empty. Unlike every other topic, values may be NaN or infinite: a diverged loss must reach the
monitor, not be dropped as malformed.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from msgs_py._labelled import DecodeError, check_unique_labels, pack, stamp_to_ns, unpack

KIND = "metrics"
LAYOUT = "skill_critic_ros.metrics/1"


@dataclass(frozen=True)
class Metrics:
    values: dict[str, float]
    stamp_ns: int = 0


def encode(values: Mapping[str, float], stamp_ns: int = 0):
    names = list(values.keys())
    for n in names:
        if not isinstance(n, str) or not n or n.strip() != n:
            raise ValueError(f"{KIND}: label {n!r} must be a non-empty str without surrounding spaces")
    return pack(LAYOUT, stamp_ns, names, np.array([float(values[n]) for n in names], np.float64))


def decode(msg) -> Metrics:
    names, v = unpack(msg, KIND, LAYOUT, ())
    check_unique_labels(KIND, names, 0)
    return Metrics(dict(zip(names, v.tolist())), stamp_to_ns(msg.header.stamp))


__all__ = ["Metrics", "encode", "decode", "LAYOUT", "DecodeError"]
