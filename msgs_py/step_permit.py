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
from msgs_py._uint64 import decode_tick, encode_tick

KIND = "step_permit"


@dataclass(frozen=True)
class StepPermit:
    up_to_tick: int


def encode(up_to_tick: int) -> UInt64:
    return encode_tick(KIND, "up_to_tick", up_to_tick)


def decode(msg) -> StepPermit:
    return StepPermit(decode_tick(KIND, msg))


__all__ = ["StepPermit", "encode", "decode", "DecodeError"]
