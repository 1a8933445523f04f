"""skill_critic_ros.nodes.common: schema-driven ROS parameters, run_node, start-up log, drop counting."""
from __future__ import annotations


import pytest
import rclpy
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from msgs_py import DecodeError
from skill_critic_ros.config import Param, ParamError
from skill_critic_ros.nodes import common

NODE = "common_demo"
SCHEMA = (
    Param("rate", float, "a rate in Hz", 0.5, 100.0),
    Param("count", int, "a count", 1, None),
    Param("mode", str, "a mode", choices=("a", "b")),
    Param("flag", bool, "a switch"),
)


@pytest.fixture
def params_dir(tmp_path, monkeypatch):
    d = tmp_path / "params"
    d.mkdir()
    (d / f"{NODE}.yaml").write_text(f"{NODE}:\n  ros__parameters:\n    rate: 10.0\n    count: 3\n    mode: a\n"
                                    "    flag: false\n")
    monkeypatch.setenv("SKILL_CRITIC_PARAMS_DIR", str(d))
    return d


@pytest.fixture
def ros_args():
    """rclpy initialised with given global arguments (what a node's argv would be)."""
    started = []

    def init(argv):
        rclpy.init(args=["prog", *argv])
        started.append(True)

    yield init
    if started:
        rclpy.try_shutdown()


def test_descriptor_carries_description_range_and_read_only():
    d = common.descriptor(SCHEMA[0])
    assert d.description == "a rate in Hz" and d.read_only
    assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (0.5, 100.0)
    d = common.descriptor(SCHEMA[1])
    assert (d.integer_range[0].from_value, d.integer_range[0].to_value) == (1, common.INT64_MAX)
    assert common.descriptor(SCHEMA[2]).additional_constraints == "one of a, b"


def test_remapped_name():
    argv = ["--ros-args", "-r", "__node:=renamed", "-r", "__ns:=robot1", "-p", "x:=1"]
    assert common.remapped_name(argv, NODE) == ("renamed", "/robot1")
    assert common.remapped_name(["-r", "__node:=x"], NODE) == (NODE, "/")  # not inside --ros-args


def test_param_node_declares_validated_values(params_dir, tmp_path, ros_args):
    f = tmp_path / "f.yaml"
    f.write_text(f"{NODE}:\n  ros__parameters:\n    rate: 7\n    mode: b\n")  # int 7 for a float parameter
    argv = ["--ros-args", "--params-file", str(f), "-p", "count:=5", "-p", "use_sim_time:=false"]
    ros_args(argv)  # rclpy sees the same arguments and would itself refuse rate=7 for a double
    node = common.ParamNode(NODE, SCHEMA, argv)
    try:
        assert node.params == {"rate": 7.0, "count": 5, "mode": "b", "flag": False}
        assert node.get_parameter("rate").type_ == Parameter.Type.DOUBLE and node.get_parameter("rate").value == 7.0
        assert node.describe_parameter("rate").floating_point_range[0].to_value == 100.0
        result = node.set_parameters([Parameter("count", value=6)])[0]
        assert not result.successful and "read-only" in result.reason
    finally:
        node.destroy_node()


def test_param_node_refuses_bad_value_naming_it(params_dir, ros_args):
    argv = ["--ros-args", "-p", "rate:=0.1"]
    ros_args(argv)
    with pytest.raises(ParamError, match=r"'common_demo.rate' = 0.1: allowed float in \[0.5, 100.0\]"):
        common.ParamNode(NODE, SCHEMA, argv)


def test_run_node_help_and_bad_parameter(params_dir, capsys):
    help_text = lambda: common.format_help("demo", NODE, SCHEMA, "A demo node.")  # noqa: E731
    assert common.run_node(lambda argv: None, ["--help"], prog="demo", help_text=help_text) == 0
    out = capsys.readouterr().out
    assert "A demo node." in out and "rate" in out and "allowed float in [0.5, 100.0]" in out and "default 10.0" in out

    def bad(argv):
        return common.ParamNode(NODE, SCHEMA, argv)

    assert common.run_node(bad, ["--ros-args", "-p", "mode:=c"], prog="demo") == common.EXIT_BAD_PARAM
    assert "'common_demo.mode' = 'c': allowed one of 'a', 'b'" in capsys.readouterr().err
    assert not rclpy.ok()  # run_node shut its context down


def test_log_startup_lists_topics_and_parameters(params_dir, ros_args):
    ros_args([])
    node = common.ParamNode(NODE, SCHEMA, [])
    try:
        node.create_publisher(JointState, "state", 10)
        node.create_subscription(JointState, "action", lambda m: None, 10)
        line = common.log_startup(node, "lockstep", node.params)
    finally:
        node.destroy_node()
    assert "mode=lockstep" in line and "publishes: /state [sensor_msgs/msg/JointState]" in line
    assert "subscribes: /action [sensor_msgs/msg/JointState]" in line and "rate=10.0" in line
    assert "/rosout" not in line and "/parameter_events" not in line


class FakeLogger:
    def __init__(self):
        self.lines = []

    def warning(self, text):
        self.lines.append(text)


def test_drop_counter_counts_every_drop_and_rate_limits_the_log():
    log = FakeLogger()
    drops = common.DropCounter(log, log_period_s=3600.0)
    drops.declare("/action", ["malformed", "stale"])
    handled = []

    def decode(msg):
        if msg is None:
            raise DecodeError("action.tick = -1: allowed [0, 2^53]")
        return msg

    cb = drops.guard("/action", decode, handled.append)
    for _ in range(5):
        cb(None)
    cb("good")
    drops.drop("/action", "stale", "old tick")
    assert handled == ["good"]
    assert drops.count("/action", "malformed") == 5 and drops.count("/action", "stale") == 1
    assert drops.as_metrics("sim/") == {"sim/dropped/action/malformed": 5.0, "sim/dropped/action/stale": 1.0}
    assert len(log.lines) == 2 and "action.tick = -1" in log.lines[0]  # one line per (topic, reason)


def test_make_executor_rejects_unknown_kind():
    with pytest.raises(ValueError, match="SKILL_CRITIC_EXECUTOR"):
        common.make_executor("multi")


def test_callbacks_end_quietly_only_once_the_context_is_shut_down():
    """A callback that fails because SIGINT shut the context down under it is part of the shutdown; while
    the context is up every exception propagates (a real error must not be hidden)."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("quiet_demo", context=ctx)
    pub = node.create_publisher(JointState, "quiet_demo", 1)
    calls = []

    def publish(msg):
        calls.append(msg)
        if msg is None:
            raise ValueError("a bug in the callback")
        pub.publish(JointState())

    cb = common.quiet_at_shutdown(ctx, publish)
    cb("ok")
    with pytest.raises(ValueError, match="a bug"):
        cb(None)
    rclpy.try_shutdown(context=ctx)
    with pytest.raises(Exception):
        publish("after shutdown")  # the raw callback fails: its publisher's context is gone
    assert cb("after shutdown") is None
    assert cb(None) is None
    assert calls == ["ok", None, "after shutdown", "after shutdown", None]
    node.destroy_node()
