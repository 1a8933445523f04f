"""Shared ROS plumbing of every skill_critic_ros node: parameters, main loop, start-up log, bad messages.

- :class:`ParamNode`: a Node whose parameters come from a schema (``skill_critic_ros.config.Param``).
  Values are resolved ROS-free by ``config.resolve`` (``params/<node>.yaml`` defaults, then every
  ``--params-file`` of argv in order, then ``-p name:=value``), validated, and handed to rclpy as
  ``parameter_overrides``, which take precedence over rclpy's own parsing of the same arguments. So the
  declared values are exactly the validated ones (rclpy alone would, e.g., refuse ``-p dt:=1`` for a
  float parameter), and ``ros2 param get/describe`` show them with their description and range. All
  parameters are read-only: nodes read them once at start-up.
- :func:`run_node`: the ``main`` of every node: ``--help``, rclpy init, spin, clean exit 0 on SIGINT /
  SIGTERM, exit 2 with the parameter's name and allowed range on a bad parameter. Nodes spin on rclpy's
  EventsExecutor driven by a spin_once() loop (lockstep ticks/s: benchmarks/lockstep_rate.py; about 1.4x
  the SingleThreadedExecutor here); ``SKILL_CRITIC_EXECUTOR=single`` switches back.
- Clean shutdown: rclpy's signal handler shuts the context down from its own thread, so a callback may
  be running when it goes. A first SIGINT therefore never raises KeyboardInterrupt (which would abort
  that callback at an arbitrary bytecode: the EventsExecutor logs it as FATAL), and every callback of a
  ``ParamNode`` that fails because the context went away under it ends quietly.
- A stuck node can be asked where it is: SIGUSR1 (``procman.STACK_DUMP_SIGNAL``) prints the Python stack
  of every thread to stderr (faulthandler) and the node goes on. The process manager sends it to a node
  that has not exited by its stop deadline, just before the SIGKILL.
- :func:`log_startup`: one line with mode, topics and parameters.
- :class:`DropCounter`: log (rate-limited), count and drop malformed or stale messages.
"""
from __future__ import annotations

import atexit
import faulthandler
import gc
import math
import os
import signal
import sys
import threading
import time
from collections import Counter
from typing import Any, Callable, Sequence

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from msgs_py import DecodeError
from skill_critic_ros import config
from skill_critic_ros.config import Param, ParamError
from skill_critic_ros.procman import STACK_DUMP_SIGNAL

INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1
EXIT_OK, EXIT_BAD_PARAM = 0, 2
DEFAULT_EXECUTOR = "events"  # measured faster than "single", see benchmarks/lockstep_rate.py


# ----------------------------------------------------------------------------------------- parameters ---
def remapped_name(argv: Sequence[str], node_name: str) -> tuple[str, str]:
    """(node name, namespace) after ``-r __node:=...`` / ``-r __ns:=...`` in the ROS arguments."""
    name, ns = node_name, "/"
    args = list(argv)
    in_ros = False
    for i, a in enumerate(args):
        if a == "--ros-args":
            in_ros = True
        elif a == "--":
            in_ros = False
        elif in_ros and a in ("-r", "--remap") and i + 1 < len(args):
            key, sep, val = args[i + 1].partition(":=")
            if sep and key == "__node":
                name = val
            elif sep and key == "__ns":
                ns = val if val.startswith("/") else "/" + val
    return name, ns


def resolve_params(node_name: str, schema: Sequence[Param], argv: Sequence[str]) -> dict:
    """Validated parameter values of a node from its YAML defaults and the parameter arguments in argv."""
    files, overrides, _rest = config.parse_ros_args(argv)
    name, ns = remapped_name(argv, node_name)
    return config.resolve(node_name, schema, files, overrides, namespace=ns, section_name=name)


def descriptor(p: Param) -> ParameterDescriptor:
    """ParameterDescriptor of a schema entry: description, allowed range / choices, read-only."""
    d = ParameterDescriptor(name=p.name, description=p.description, read_only=True)
    if p.choices is not None:
        d.additional_constraints = "one of " + ", ".join(str(c) for c in p.choices)
    elif p.type is float and (p.low is not None or p.high is not None):
        d.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if p.low is None else float(p.low),
            to_value=math.inf if p.high is None else float(p.high), step=0.0)]
    elif p.type is int and (p.low is not None or p.high is not None):
        d.integer_range = [IntegerRange(
            from_value=INT64_MIN if p.low is None else int(p.low),
            to_value=INT64_MAX if p.high is None else int(p.high), step=1)]
    return d


def _ros_value(p: Param, value: Any) -> Any:
    if p.type is list and value and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        if any(isinstance(v, float) for v in value):
            return [float(v) for v in value]  # rclpy needs one element type: [1, 2.5] -> DOUBLE_ARRAY
    return value


def parameter_overrides(schema: Sequence[Param], values: dict) -> list[Parameter]:
    return [Parameter(p.name, value=_ros_value(p, values[p.name])) for p in schema]


def declare_params(node: Node, schema: Sequence[Param], values: dict) -> dict:
    """Declare every schema entry on ``node`` with its descriptor; return the declared values."""
    out = {}
    for p in schema:
        declared = node.declare_parameter(p.name, _ros_value(p, values[p.name]), descriptor(p)).value
        out[p.name] = list(declared) if p.type is list else declared
    return out


class ParamNode(Node):
    """A Node whose parameters are resolved and validated from a schema before the node exists.

    ``self.params`` holds the values (plain Python types). Raises ``ParamError`` (naming the parameter
    and its allowed range) before any ROS entity is created when a value is bad.
    """

    def __init__(self, node_name: str, schema: Sequence[Param], argv: Sequence[str], **kwargs) -> None:
        values = resolve_params(node_name, schema, argv)
        super().__init__(node_name, parameter_overrides=parameter_overrides(schema, values), **kwargs)
        self.schema = tuple(schema)
        self.params = declare_params(self, schema, values)

    def create_subscription(self, msg_type, topic, callback, *args, **kwargs):
        return super().create_subscription(msg_type, topic, quiet_at_shutdown(self.context, callback), *args, **kwargs)

    def create_timer(self, timer_period_sec, callback, *args, **kwargs):
        return super().create_timer(timer_period_sec, quiet_at_shutdown(self.context, callback), *args, **kwargs)


def quiet_at_shutdown(context, callback: Callable) -> Callable:
    """``callback``, except that an exception raised once ``context`` is shut down ends it quietly.

    SIGINT shuts the context down from rclpy's signal thread, possibly while the callback runs; its next
    publish then raises (the publisher's context is gone). That is part of the shutdown, not an error to
    log (the EventsExecutor logs every escaping exception as FATAL). While the context is up, exceptions
    propagate as before.
    """

    def run(*args):
        try:
            return callback(*args)
        except Exception:
            if context.ok():
                raise
            return None

    return run


def format_help(prog: str, node_name: str, schema: Sequence[Param], description: str = "") -> str:
    """Usage text: how to pass parameters and every parameter with its default and allowed values."""
    try:
        dflt = config.defaults(node_name, schema)
    except (ParamError, FileNotFoundError) as e:
        dflt = {}
        description = f"{description}\n(defaults unavailable: {e})"
    lines = [f"usage: {prog} [--ros-args [--params-file FILE] [-p NAME:=VALUE] ...]", ""]
    if description:
        lines += [description.strip(), ""]
    lines.append(f"parameters (defaults from {config.params_dir() / (node_name + '.yaml')}):")
    width = max((len(p.name) for p in schema), default=0)
    for p in schema:
        lines.append(f"  {p.name:<{width}}  {p.description}")
        lines.append(f"  {'':<{width}}  default {dflt.get(p.name, '?')!r}; allowed {p.allowed()}")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------- main ---
def _is_help(argv: Sequence[str]) -> bool:
    _files, _over, rest = config.parse_ros_args(argv)
    return "-h" in rest or "--help" in rest


def make_executor(kind: str | None = None):
    """The executor of every node: ``single`` (SingleThreadedExecutor) or ``events`` (rclpy's
    experimental EventsExecutor). ``$SKILL_CRITIC_EXECUTOR`` selects it (benchmarks compare both)."""
    kind = kind or os.environ.get("SKILL_CRITIC_EXECUTOR", DEFAULT_EXECUTOR)
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    if kind == "single":
        return SingleThreadedExecutor()
    raise ValueError(f"SKILL_CRITIC_EXECUTOR = {kind!r}: allowed 'single' or 'events'")


SPIN_TIMEOUT_S = 0.1  # bounds the time a node may take to notice a shutdown while nothing arrives


def spin(executor) -> None:
    """Spin until the context shuts down (SIGINT/SIGTERM). A spin_once() loop for both executors (the
    EventsExecutor's spin() does not return on shutdown in this rclpy wheel); spin_once blocks until the
    next event or SPIN_TIMEOUT_S. An exception raised by a callback that ran while the context was being
    shut down (e.g. publishing on a publisher whose context is gone) is part of the shutdown, not an
    error; any other exception propagates."""
    while rclpy.ok():
        try:
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        except ExternalShutdownException:
            return
        except Exception:
            if rclpy.ok():
                raise
            return


def run_node(node_factory: Callable[[list[str]], Node], argv: Sequence[str] | None = None, *,
             prog: str | None = None, help_text: Callable[[], str] | None = None) -> int:
    """Run one node until shutdown; returns the process exit code.

    ``node_factory(argv)`` builds the node (after ``rclpy.init``). ``--help`` prints ``help_text()`` and
    returns 0 without starting ROS. A ``ParamError`` at construction prints the message (it names the
    parameter and its allowed range) and returns 2. SIGINT/SIGTERM (rclpy's handler shuts the context
    down, spin raises ExternalShutdownException or returns) end the node cleanly with 0, also when the
    shutdown makes the node's construction fail (it may block, e.g. waiting for env_spec); the first
    SIGINT lets the running callback finish (:class:`_FirstSigintOnly`), a second one raises
    KeyboardInterrupt.
    Executor: :func:`make_executor` (never the MultiThreadedExecutor, which stalls in this wheel, rclpy#1452).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    prog = prog or (sys.argv[0].rsplit("/", 1)[-1] if sys.argv and sys.argv[0] else "node")
    try:
        if _is_help(argv):
            print(help_text() if help_text else f"usage: {prog} [--ros-args ...]")
            return EXIT_OK
    except ParamError as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return EXIT_BAD_PARAM
    _register_stack_dump()
    sigint = _FirstSigintOnly()
    # Exit promptly: freeze the heap at exit, so the interpreter's final collections skip it (over torch's
    # objects they took ~1 s of a policy node's exit, 0.25 s without them); the process ends anyway.
    atexit.register(gc.freeze)
    node = executor = None
    try:
        rclpy.init(args=[prog, *argv])
        sigint.armed = True
        try:
            node = node_factory(argv)
        except ParamError as e:
            print(f"{prog}: {e}", file=sys.stderr, flush=True)
            return EXIT_BAD_PARAM
        executor = make_executor()
        executor.add_node(node)
        spin(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if not sigint.armed or rclpy.ok():
            raise
        # the context was shut down under the start-up (e.g. while waiting for env_spec): a clean exit
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=0.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()  # also uninstalls rclpy's signal handlers
        sigint.restore()
    return EXIT_OK


def _register_stack_dump() -> None:
    """``kill -USR1 <pid>`` (STACK_DUMP_SIGNAL): print every thread's Python stack to stderr, go on running.
    faulthandler writes from the C signal handler, so this works also when a thread holds the GIL."""
    try:
        faulthandler.register(STACK_DUMP_SIGNAL, all_threads=True)
    except (ValueError, OSError):  # a stderr without a file descriptor (an embedding host): no dumps then
        pass


class _FirstSigintOnly:
    """The Python-level SIGINT handler of a node, installed before ``rclpy.init``, which puts rclpy's own
    handler on top of it: rclpy's handler shuts the context down, then calls this one.

    Python's default raises KeyboardInterrupt at whatever bytecode the main thread is running: inside a
    callback (the callback is left half done and the EventsExecutor logs it as FATAL) or inside the
    teardown. So, once rclpy's handler is in place (``armed``), the first SIGINT only counts: the spin
    loop sees the context shut down. A second SIGINT raises KeyboardInterrupt, for a callback that does
    not return; so does one that comes before ``rclpy.init`` has installed its handler.
    """

    def __init__(self) -> None:
        self.armed = False
        self.count = 0
        self.previous = None
        self.installed = threading.current_thread() is threading.main_thread()  # Python's rule for handlers
        if self.installed:
            self.previous = signal.signal(signal.SIGINT, self)

    def __call__(self, signum, frame) -> None:
        self.count += 1
        if not self.armed or self.count > 1:
            raise KeyboardInterrupt

    def restore(self) -> None:
        if self.installed:
            signal.signal(signal.SIGINT, self.previous)


# ------------------------------------------------------------------------------------------- logging ---
_INTERNAL_TOPICS = ("/rosout", "/parameter_events")


def _type_name(msg_type) -> str:
    mod = msg_type.__module__.split(".")  # e.g. sensor_msgs.msg._joint_state
    return f"{mod[0]}/{mod[1]}/{msg_type.__name__}"


def log_startup(node: Node, mode: str, params: dict | None = None) -> str:
    """Log (and return) one line: node, mode, published and subscribed topics with types, parameters."""
    pubs = [f"{p.topic_name} [{_type_name(p.msg_type)}]" for p in node.publishers
            if p.topic_name not in _INTERNAL_TOPICS]
    subs = [f"{s.topic_name} [{_type_name(s.msg_type)}]" for s in node.subscriptions
            if s.topic_name not in _INTERNAL_TOPICS]
    par = ", ".join(f"{k}={v!r}" for k, v in (params or {}).items())
    line = (f"{node.get_fully_qualified_name()} up, mode={mode}; publishes: {', '.join(pubs) or '-'}; "
            f"subscribes: {', '.join(subs) or '-'}; parameters: {par or '-'}")
    node.get_logger().info(line)
    return line


class DropCounter:
    """Count and log messages that are dropped (malformed, stale, ...), per (topic, reason).

    The first drop of each (topic, reason) is logged at once, later ones at most every ``log_period_s``
    with the number dropped since, so a flood of bad messages cannot flood the log.
    """

    def __init__(self, logger, log_period_s: float = 5.0) -> None:
        self._logger = logger
        self._period = log_period_s
        self.counts: Counter[tuple[str, str]] = Counter()
        self._last_log: dict[tuple[str, str], tuple[float, int]] = {}

    def declare(self, topic: str, reasons: Sequence[str]) -> None:
        """Report these counters from the start (as 0), so monitors see them before the first drop."""
        for r in reasons:
            self.counts.setdefault((topic, r), 0)

    def drop(self, topic: str, reason: str, detail: str) -> None:
        key = (topic, reason)
        self.counts[key] += 1
        now = time.monotonic()
        last = self._last_log.get(key)
        if last is None or now - last[0] >= self._period:
            since = self.counts[key] - (last[1] if last else 0)
            self._logger.warning(f"dropped {reason} message on '{topic}' ({since} since last report, "
                                 f"{self.counts[key]} total): {detail}")
            self._last_log[key] = (now, self.counts[key])

    def count(self, topic: str, reason: str) -> int:
        return self.counts[(topic, reason)]

    def as_metrics(self, prefix: str) -> dict[str, float]:
        """``{prefix}dropped/<topic>/<reason>: count`` for every counter (for the metrics topic)."""
        return {f"{prefix}dropped/{t.strip('/')}/{r}": float(n) for (t, r), n in sorted(self.counts.items())}

    def guard(self, topic: str, decode: Callable[[Any], Any], handler: Callable[[Any], None]) -> Callable:
        """Subscription callback: decode the message; on DecodeError count + log + drop, else handle it."""

        def callback(msg) -> None:
            try:
                decoded = decode(msg)
            except DecodeError as e:
                self.drop(topic, "malformed", str(e))
                return
            handler(decoded)

        return callback
