"""``step_permit`` topic (trainer -> sim_bridge): the optional clock gate of lockstep mode.

Wire type std_msgs/UInt64: ``data`` = the highest tick sim_bridge may publish. Only used when sim_bridge
runs with ``step_gate: true``; then it publishes no state (and no /clock) with a tick above the largest
permit received. A permit is a high-water mark, not an increment: duplicates and reordering are harmless,
and the trainer can grant several ticks at once (e.g. permit = current tick + ticks until its next update).
Published TRANSIENT_LOCAL, depth 1, so a sim_bridge that starts late gets the current permit.
"""
from __future__ import annotations

from dataclasses import dataclass

from std_msgs.msg import UInt64

from msgs_py._labelled import DecodeError

KIND = "step_permit"


@dataclass(frozen=True)
class StepPermit:
    up_to_tick: int


def encode(up_to_tick: int) -> UInt64:
    if isinstance(up_to_tick, bool) or not isinstance(up_to_tick, int) or not 0 <= up_to_tick < 2**64:
        raise ValueError(f"{KIND}.up_to_tick = {up_to_tick!r}: allowed int in [0, 2^64)")
    return UInt64(data=up_to_tick)


def decode(msg) -> StepPermit:
    if not isinstance(msg, UInt64):
        raise DecodeError(f"{KIND}: expected std_msgs/msg/UInt64, got {type(msg).__name__}")
    return StepPermit(int(msg.data))


__all__ = ["StepPermit", "encode", "decode", "DecodeError"]
