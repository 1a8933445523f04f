"""skill_critic_ros.config: ROS-free parameter resolution from ROS-format YAML."""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from skill_critic_ros import config
from skill_critic_ros.config import Param, ParamError

NODE = "demo_node"
SCHEMA = (
    Param("rate", float, "a rate", 0.0, 100.0),
    Param("count", int, "a count", 1, 10),
    Param("name", str, "a name"),
    Param("enabled", bool, "a switch"),
    Param("mode", str, "a mode", choices=("fast", "slow")),
    Param("sizes", list, "layer sizes"),
    Param("nested.depth", int, "a nested parameter", 0),
)
DEFAULTS = """
demo_node:
  ros__parameters:
    rate: 10.0
    count: 3
    name: base
    enabled: false
    mode: fast
    sizes: [64, 64]
    nested:
      depth: 2
"""


@pytest.fixture
def params_dir(tmp_path, monkeypatch) -> Path:
    d = tmp_path / "params"
    (d / "tasks").mkdir(parents=True)
    (d / f"{NODE}.yaml").write_text(DEFAULTS)
    monkeypatch.setenv("SKILL_CRITIC_PARAMS_DIR", str(d))
    return d


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# --------------------------------------------------------------------------------------- resolution ---
def test_defaults_come_from_the_node_yaml(params_dir):
    v = config.resolve(NODE, SCHEMA)
    assert v == {"rate": 10.0, "count": 3, "name": "base", "enabled": False, "mode": "fast", "sizes": [64, 64],
                 "nested.depth": 2}


def test_resolution_order_defaults_files_overrides(params_dir, tmp_path):
    f1 = write(tmp_path / "f1.yaml", "/**:\n  ros__parameters:\n    rate: 1.0\n    count: 4\n    name: one\n"
                                     "demo_node:\n  ros__parameters:\n    count: 5\n")
    f2 = write(tmp_path / "f2.yaml", "demo_node:\n  ros__parameters:\n    name: two\n")
    v = config.resolve(NODE, SCHEMA, [f1, f2], {"rate": 7.5})
    # rate: override > f1; count: node section > /** within f1; name: later file > earlier file
    assert (v["rate"], v["count"], v["name"]) == (7.5, 5, "two")
    assert config.resolve(NODE, SCHEMA, [f2, f1])["name"] == "one"  # file order matters


def test_namespaced_section_wins_over_plain_name(params_dir, tmp_path):
    f = write(tmp_path / "ns.yaml", "demo_node:\n  ros__parameters:\n    count: 5\n"
                                    "/robot1/demo_node:\n  ros__parameters:\n    count: 6\n")
    assert config.resolve(NODE, SCHEMA, [f], namespace="/robot1")["count"] == 6
    assert config.resolve(NODE, SCHEMA, [f])["count"] == 5  # another namespace: only the plain section


def test_remapped_node_reads_its_own_section(params_dir, tmp_path):
    f = write(tmp_path / "r.yaml", "demo_node:\n  ros__parameters:\n    count: 5\n"
                                   "other_name:\n  ros__parameters:\n    count: 9\n")
    assert config.resolve(NODE, SCHEMA, [f], section_name="other_name")["count"] == 9


def test_task_overlay_file(params_dir):
    write(params_dir / "tasks" / "maze.yaml", "/**:\n  ros__parameters:\n    rate: 2.0\n")
    f = config.task_params_file("maze")
    assert f == params_dir / "tasks" / "maze.yaml" and config.task_params_file("none") is None
    assert config.resolve(NODE, SCHEMA, [f])["rate"] == 2.0


# ------------------------------------------------------------------------------- unknown / missing ---
def test_unknown_parameters(params_dir, tmp_path):
    wild = write(tmp_path / "w.yaml", "/**:\n  ros__parameters:\n    other_nodes_param: 1\n")
    assert config.resolve(NODE, SCHEMA, [wild])["count"] == 3  # another node's parameter under /**: ignored
    with pytest.raises(ParamError, match="unknown parameter 'demo_node.other_nodes_param'"):
        config.resolve(NODE, SCHEMA, [wild], ignore_unknown_in_files=False)
    typo = write(tmp_path / "t.yaml", "demo_node:\n  ros__parameters:\n    cuont: 4\n")
    with pytest.raises(ParamError, match="unknown parameter 'demo_node.cuont' in section 'demo_node'"):
        config.resolve(NODE, SCHEMA, [typo])  # a typo in the node's own section is never ignored
    with pytest.raises(ParamError, match="unknown parameter 'demo_node.bogus'"):
        config.resolve(NODE, SCHEMA, overrides={"bogus": 1})


def test_rclpy_builtin_parameters_are_not_errors(params_dir, tmp_path):
    f = write(tmp_path / "b.yaml", "demo_node:\n  ros__parameters:\n    use_sim_time: true\n"
                                   "    qos_overrides:\n      /state:\n        publisher:\n          depth: 5\n")
    v = config.resolve(NODE, SCHEMA, [f], {"use_sim_time": True})
    assert "use_sim_time" not in v and v["count"] == 3


def test_missing_and_extra_defaults(params_dir):
    with pytest.raises(ParamError, match=r"no default for \['extra'\]"):
        config.defaults(NODE, SCHEMA + (Param("extra", int, "not in the YAML"),))
    with pytest.raises(ParamError, match=r"unknown parameters \['sizes'\]"):
        config.defaults(NODE, [p for p in SCHEMA if p.name != "sizes"])


@pytest.mark.parametrize("text,match", [
    ("demo_node: [1, 2", "not valid YAML"),
    ("- a\n- b\n", "top level must be a mapping"),
    ("demo_node:\n  rate: 1.0\n", "must contain 'ros__parameters'"),
    ("demo_node:\n  ros__parameters: [1]\n", "must be a mapping"),
])
def test_malformed_files(params_dir, tmp_path, text, match):
    with pytest.raises(ParamError, match=match):
        config.resolve(NODE, SCHEMA, [write(tmp_path / "bad.yaml", text)])


def test_missing_file_is_a_param_error(params_dir, tmp_path):
    with pytest.raises(ParamError, match="cannot read parameter file"):
        config.resolve(NODE, SCHEMA, [tmp_path / "nope.yaml"])


# ---------------------------------------------------------------------------------- ranges / typing ---
@pytest.mark.parametrize("name,value,match", [
    ("rate", -0.1, r"'demo_node.rate' = -0.1: allowed float in \[0.0, 100.0\]"),
    ("rate", 100.5, r"allowed float in \[0.0, 100.0\]"),
    ("rate", math.nan, "must be finite"),
    ("rate", math.inf, "must be finite"),
    ("rate", "fast", "expected float"),
    ("count", 0, r"'demo_node.count' = 0: allowed int in \[1, 10\]"),
    ("count", 11, r"allowed int in \[1, 10\]"),
    ("count", 2.0, "expected int"),
    ("count", True, "expected int"),  # bool is not an int here
    ("enabled", 1, "expected bool"),
    ("enabled", "yes", "expected bool"),
    ("name", 5, "expected str"),
    ("mode", "medium", "allowed one of 'fast', 'slow'"),
    ("sizes", 64, "expected a list"),
    ("nested.depth", -1, r"allowed int in \[0, inf\]"),
])
def test_bad_values_name_the_parameter_and_range(params_dir, name, value, match):
    with pytest.raises(ParamError, match=match):
        config.resolve(NODE, SCHEMA, overrides={name: value})


def test_range_bounds_are_inclusive_and_ints_widen_to_float(params_dir):
    v = config.resolve(NODE, SCHEMA, overrides={"rate": 100, "count": 10})
    assert v["rate"] == 100.0 and isinstance(v["rate"], float) and v["count"] == 10
    v = config.resolve(NODE, SCHEMA, overrides={"rate": 0, "count": 1, "sizes": (1, 2)})
    assert v["rate"] == 0.0 and v["sizes"] == [1, 2]


# ------------------------------------------------------------------------------------ parse_ros_args ---
def test_parse_ros_args_ros_form():
    files, over, rest = config.parse_ros_args(
        ["--verbose", "--ros-args", "--params-file", "a.yaml", "-p", "rate:=2.5", "-p", "enabled:=true",
         "-r", "__ns:=/x", "--param", "name:=hello", "--log-level", "debug", "--params-file", "b.yaml"])
    assert files == ["a.yaml", "b.yaml"]
    assert over == {"rate": 2.5, "enabled": True, "name": "hello"}
    assert rest == ["--verbose"]


def test_parse_ros_args_plain_form_and_typing():
    files, over, rest = config.parse_ros_args(["--params-file", "f.yaml", "--set", "count=3", "--set",
                                               "rate=3.0", "--set", "sizes=[1, 2]", "--set", "name=abc", "x"])
    assert files == ["f.yaml"] and rest == ["x"]
    assert over == {"count": 3, "rate": 3.0, "sizes": [1, 2], "name": "abc"}
    assert type(over["count"]) is int and type(over["rate"]) is float


def test_parse_ros_args_p_only_inside_ros_args():
    files, over, rest = config.parse_ros_args(["-p", "a:=1", "--ros-args", "-p", "b:=2", "--", "-p", "c:=3"])
    assert over == {"b": 2} and rest == ["-p", "a:=1", "-p", "c:=3"]


@pytest.mark.parametrize("argv,match", [
    (["--ros-args", "-p", "rate"], "-p expects name:=value"),
    (["--ros-args", "-p"], "-p expects a value"),
    (["--set", "rate"], "--set expects name=value"),
    (["--params-file"], "--params-file expects a value"),
])
def test_parse_ros_args_errors(argv, match):
    with pytest.raises(ParamError, match=match):
        config.parse_ros_args(argv)


def test_parse_value_follows_yaml_scalars():
    assert [config.parse_value(t) for t in ("1", "1.0", "1e-3", "-2E+2", "true", "False", "abc", "'7'", "1e")] == \
        [1, 1.0, 1e-3, -200.0, True, False, "abc", "7", "1e"]


def test_params_dir_of_the_checkout(monkeypatch):
    monkeypatch.delenv("SKILL_CRITIC_PARAMS_DIR", raising=False)
    root = Path(config.__file__).resolve().parents[1]
    assert config.params_dir() == root / "params"  # running from the checkout: its own params/


def test_exponent_floats_in_files_are_floats_as_in_ros(params_dir, tmp_path):
    f = write(tmp_path / "e.yaml", "demo_node:\n  ros__parameters:\n    rate: 5e1\n    name: '1e3'\n")
    v = config.resolve(NODE, SCHEMA, [f])
    assert v["rate"] == 50.0 and v["name"] == "1e3"  # quoted stays a string
