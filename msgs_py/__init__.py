"""Topic contract of skill_critic_ros: encode/decode of every topic, on common_interfaces types only.

One module per message kind (``state``, ``action``, ``skill``, ``weights``, ``metrics``, ``reset``,
``step_permit``, ``step_request``, ``clock``, ``env_spec``); each has ``encode(...) -> msg`` and
``decode(msg) -> dataclass``. Decoding validates layout tags, labels, sizes, integer fields and
finiteness and raises exactly one exception type, :class:`DecodeError`, whose message names the offending
field. ``qos`` holds the QoS profiles and ``topics`` the default (relative) topic names. docs/TOPICS.md
describes the contract.
"""
from msgs_py._labelled import MAX_EXACT_INT, DecodeError

__all__ = ["DecodeError", "MAX_EXACT_INT"]
