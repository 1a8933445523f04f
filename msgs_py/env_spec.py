"""``env_spec`` topic (sim_bridge -> everyone): the EnvSpec of the running environment, latched.

Wire type std_msgs/String holding JSON ``{"layout": "skill_critic_ros.env_spec/1", "dt": <s per tick>,
"spec": EnvSpec.to_dict()}``. Published once, TRANSIENT_LOCAL depth 1: a node that joins at any time can
check that its checkpoint's observation labels and action size match the simulation it talks to.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass

from std_msgs.msg import String

from msgs_py._labelled import DecodeError
from sim_bridge.env_api import EnvSpec

KIND = "env_spec"
LAYOUT = "skill_critic_ros.env_spec/1"


@dataclass(frozen=True)
class EnvInfo:
    spec: EnvSpec
    dt: float  # simulated seconds per tick


def encode(spec: EnvSpec, dt: float) -> String:
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"{KIND}.dt = {dt!r}: must be a positive number")
    return String(data=json.dumps({"layout": LAYOUT, "dt": float(dt), "spec": spec.to_dict()}))


def decode(msg) -> EnvInfo:
    if not isinstance(msg, String):
        raise DecodeError(f"{KIND}: expected std_msgs/msg/String, got {type(msg).__name__}")
    try:
        doc = json.loads(msg.data)
    except json.JSONDecodeError as e:
        raise DecodeError(f"{KIND}.data: not JSON: {e}") from None
    if not isinstance(doc, dict) or doc.get("layout") != LAYOUT:
        got = doc.get("layout") if isinstance(doc, dict) else type(doc).__name__
        raise DecodeError(f"{KIND}.data.layout: expected {LAYOUT!r}, got {got!r}")
    dt = doc.get("dt")
    if not isinstance(dt, (int, float)) or isinstance(dt, bool) or not (math.isfinite(dt) and dt > 0):
        raise DecodeError(f"{KIND}.data.dt = {dt!r}: expected a positive number")
    try:
        spec = EnvSpec.from_dict(doc["spec"])
    except (KeyError, TypeError, ValueError) as e:
        raise DecodeError(f"{KIND}.data.spec: invalid EnvSpec: {type(e).__name__}: {e}") from None
    return EnvInfo(spec, float(dt))


__all__ = ["EnvInfo", "encode", "decode", "DecodeError"]
