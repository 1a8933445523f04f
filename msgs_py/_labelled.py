"""Labelled float64 vectors on sensor_msgs/JointState: the shared wire layout of state, action, skill, metrics.

Why JointState: it is the common_interfaces type that carries a header and parallel ``name[]`` /
``position[]`` arrays, so ``ros2 topic echo`` shows every value next to its label, and one message is one
atomic tick (no pairing of messages). Layout of every such message::

    header.stamp     simulated time of the tick (tick * dt), or wall time for metrics
    header.frame_id  layout tag, e.g. "skill_critic_ros.state/2" (kind and version; not a TF frame)
    name[]           fixed header labels first (e.g. tick, episode), then the payload labels
    position[]       one float64 per label
    velocity[], effort[]  empty

Integers (tick, episode, ...) travel as float64, which represents every integer up to 2^53 exactly (a
tick counter at 100 kHz needs 2850 years to get there); encoders refuse larger values and decoders refuse
non-integral, negative or too-large ones, so no count is ever silently rounded (float32 would round past
2^24 = 16.7 M ticks, reached in a long training run).
"""
from __future__ import annotations

import array
import math
from functools import lru_cache
from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState

MAX_EXACT_INT = 2**53  # largest integer such that every integer in [0, MAX_EXACT_INT] is exact in float64


class DecodeError(ValueError):
    """A received message does not follow the topic contract. The message names the offending field."""


# ------------------------------------------------------------------------------------------ encoding ---
def check_int(kind: str, label: str, value, low: int = 0) -> int:
    """Encoder-side check of an integer field (ValueError: a bug of the sender, not a wire error)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{kind}.{label}: expected an int, got {value!r}")
    v = int(value)
    if not low <= v <= MAX_EXACT_INT:
        raise ValueError(f"{kind}.{label} = {v}: allowed [{low}, 2^53]")
    return v


MAX_STAMP_S = 2**31 - 1  # builtin_interfaces/Time.sec is an int32 (68 years of simulated time)


def stamp_from_ns(stamp_ns: int) -> Time:
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    if not 0 <= sec <= MAX_STAMP_S:
        raise ValueError(f"stamp_ns = {stamp_ns}: allowed 0 .. {MAX_STAMP_S} s (builtin_interfaces/Time)")
    return Time(sec=sec, nanosec=nsec)


def stamp_to_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


@lru_cache(maxsize=64)
def indexed_labels(prefix: str, n: int) -> tuple[str, ...]:
    """Payload labels of an unnamed vector: ``a_0 .. a_{n-1}``."""
    return tuple(f"{prefix}_{i}" for i in range(n))


def pack(layout: str, stamp_ns: int, names: list[str], values: np.ndarray) -> JointState:
    """A JointState with the given layout tag, labels and float64 values (len(names) == len(values))."""
    msg = JointState()
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.header.frame_id = layout
    msg.name = names
    buf = array.array("d")
    buf.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    msg.position = buf  # array.array('d') is assigned without per-element Python checks
    return msg


def float_payload(kind: str, what: str, values, n: int | None = None) -> np.ndarray:
    """Encoder-side check of a float vector: 1-D, finite, optionally of length n."""
    arr = np.asarray(values, dtype=np.float64).reshape(-1)
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{kind}.{what}: expected {n} values, got {arr.shape[0]}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{kind}.{what}: not finite: {arr.tolist()}")
    return arr


# ------------------------------------------------------------------------------------------ decoding ---
def unpack(msg, kind: str, layout: str, header: Sequence[str]) -> tuple[list[str], np.ndarray]:
    """Check type, layout tag, label/value counts and the header labels; return (names, float64 values)."""
    if not isinstance(msg, JointState):
        raise DecodeError(f"{kind}: expected sensor_msgs/msg/JointState, got {type(msg).__name__}")
    if msg.header.frame_id != layout:
        raise DecodeError(f"{kind}.header.frame_id: expected layout tag {layout!r}, got {msg.header.frame_id!r}")
    names = msg.name
    values = np.frombuffer(msg.position, dtype=np.float64) if len(msg.position) else np.zeros(0)
    if len(names) != values.shape[0]:
        raise DecodeError(f"{kind}.position: {values.shape[0]} values for {len(names)} labels in name[]")
    if len(msg.velocity) or len(msg.effort):
        raise DecodeError(f"{kind}.velocity/effort: must be empty, got {len(msg.velocity)}/{len(msg.effort)} values")
    nh = len(header)
    if len(names) < nh:
        raise DecodeError(f"{kind}.name: expected the header labels {list(header)} first, got {list(names)}")
    for i in range(nh):
        if names[i] != header[i]:
            raise DecodeError(f"{kind}.name[{i}]: expected {header[i]!r}, got {names[i]!r}")
    return names, values


def get_int(kind: str, label: str, value: float, low: int = 0) -> int:
    """Decode an integer field carried as float64: finite, integral, within [low, 2^53]."""
    if not math.isfinite(value) or value != math.floor(value):
        raise DecodeError(f"{kind}.{label} = {value!r}: not an integer")
    if not low <= value <= MAX_EXACT_INT:
        raise DecodeError(f"{kind}.{label} = {int(value)}: allowed [{low}, 2^53]")
    return int(value)


def get_flag(kind: str, label: str, value: float) -> bool:
    if value == 0.0:
        return False
    if value == 1.0:
        return True
    raise DecodeError(f"{kind}.{label} = {value!r}: a flag must be 0 or 1")


def get_finite(kind: str, label: str, value: float) -> float:
    if not math.isfinite(value):
        raise DecodeError(f"{kind}.{label} = {value!r}: not finite")
    return float(value)


def check_labels(kind: str, names: Sequence[str], start: int, expected: Sequence[str]) -> None:
    """The payload labels name[start:] must equal ``expected`` (same count, same order)."""
    if tuple(names[start:]) == tuple(expected):
        return
    got = len(names) - start
    if got != len(expected):
        raise DecodeError(f"{kind}.name: expected {len(expected)} payload values after the header, got {got}")
    for i, lab in enumerate(expected):
        if names[start + i] != lab:
            raise DecodeError(f"{kind}.name[{start + i}]: expected {lab!r}, got {names[start + i]!r}")


def check_unique_labels(kind: str, names: Sequence[str], start: int) -> None:
    seen = set()
    for i in range(start, len(names)):
        lab = names[i]
        if not lab or lab.strip() != lab:
            raise DecodeError(f"{kind}.name[{i}] = {lab!r}: labels must be non-empty without surrounding spaces")
        if lab in seen:
            raise DecodeError(f"{kind}.name[{i}] = {lab!r}: duplicate label")
        seen.add(lab)


def finite_payload(kind: str, names: Sequence[str], values: np.ndarray, start: int) -> np.ndarray:
    """values[start:] as float32, finite (also in float32); the error names the first bad label."""
    with np.errstate(over="ignore"):
        payload = values[start:].astype(np.float32)
    ok = np.isfinite(payload)
    if not ok.all():
        i = int(np.argmin(ok))
        raise DecodeError(f"{kind}.position[{start + i}] ({names[start + i]}) = {values[start + i]!r}: "
                          "not finite (or outside the float32 range)")
    return payload
