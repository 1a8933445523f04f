"""launch/skill_critic.launch.py: structure, executables, parameter files and arguments.

PyPI has no ROS 2 ``launch`` / ``launch_ros``, so the file is run here against small stand-ins that record
what it builds (the Node actions with their executables, parameter files and parameter dicts); with the
real packages installed (a ROS installation), the last test also generates the real description.
"""
from __future__ import annotations

import ast
import importlib.util
import sys
import types
from pathlib import Path

import pytest

from ros_helpers import ROOT
from skill_critic_ros import bringup, config

LAUNCH_FILE = ROOT / "launch" / "skill_critic.launch.py"


def executables() -> dict[str, str]:
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "EXECUTABLES" for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError("setup.py has no EXECUTABLES dict")


# ------------------------------------------------------------------------- stand-ins for launch ---
class Recorded:
    def __init__(self, *args, **kwargs) -> None:
        self.args, self.kwargs = args, kwargs


class LaunchConfiguration:
    used: set[str] = set()

    def __init__(self, name: str) -> None:
        self.name = name
        LaunchConfiguration.used.add(name)

    def perform(self, context) -> str:
        return context.launch_configurations[self.name]


def _stub_modules() -> dict[str, types.ModuleType]:
    mods = {name: types.ModuleType(name) for name in
            ("launch", "launch.actions", "launch.substitutions", "launch_ros", "launch_ros.actions")}
    mods["launch"].LaunchDescription = lambda entities: list(entities)
    for cls in ("DeclareLaunchArgument", "LogInfo", "OpaqueFunction", "Shutdown"):
        setattr(mods["launch.actions"], cls, type(cls, (Recorded,), {}))
    mods["launch.substitutions"].LaunchConfiguration = LaunchConfiguration
    mods["launch_ros.actions"].Node = type("Node", (Recorded,), {})
    return mods


@pytest.fixture
def launch_module(monkeypatch):
    """The launch file imported against the stand-ins, with the checkout as the package's share dir."""
    for name, mod in _stub_modules().items():
        monkeypatch.setitem(sys.modules, name, mod)
    import ament_index_python.packages as aip

    monkeypatch.setattr(aip, "get_package_share_directory", lambda pkg: str(ROOT))
    spec = importlib.util.spec_from_file_location("skill_critic_launch", LAUNCH_FILE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def generate(mod, **arguments) -> tuple[list, list]:
    """(declared argument names, Node actions) for the given launch arguments (others: defaults)."""
    entities = mod.generate_launch_description()
    declared = {e.args[0]: e.kwargs["default_value"] for e in entities if type(e).__name__ == "DeclareLaunchArgument"}
    (opaque,) = [e for e in entities if type(e).__name__ == "OpaqueFunction"]
    unknown = set(arguments) - set(declared)
    assert not unknown, f"not declared: {unknown}"
    context = types.SimpleNamespace(launch_configurations={**declared, **arguments})
    actions = opaque.kwargs["function"](context)
    return list(declared), [a for a in actions if type(a).__name__ == "Node"]


# ------------------------------------------------------------------------------------------ tests ---
def test_launch_file_parses_and_defines_generate_launch_description():
    tree = ast.parse(LAUNCH_FILE.read_text())
    funcs = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert "generate_launch_description" in funcs


@pytest.mark.parametrize("arguments,expected", [
    ({}, ["sim_bridge", "skill_selector", "ll_policy", "trainer"]),
    ({"algo": "sac"}, ["sim_bridge", "ll_policy", "trainer"]),
    ({"mode": "infer", "checkpoint": "runs/x/checkpoint.pt"}, ["sim_bridge", "skill_selector", "ll_policy"]),
    ({"task": "gym:Pendulum-v1"}, ["gym_bridge", "skill_selector", "ll_policy", "trainer"]),
    ({"task": "curvy_tunnel", "algo": "spirl", "seed": "3", "namespace": "/robot1"},
     ["sim_bridge", "skill_selector", "ll_policy", "trainer"]),
])
def test_nodes_executables_parameter_files_and_parameters(launch_module, arguments, expected):
    LaunchConfiguration.used.clear()
    declared, nodes = generate(launch_module, **arguments)
    assert LaunchConfiguration.used <= set(declared)  # every argument read is declared
    assert [n.kwargs["executable"] for n in nodes] == expected
    exes = executables()
    for n in nodes:
        kw = n.kwargs
        assert kw["package"] == "skill_critic_ros" and kw["executable"] in exes, kw["executable"]
        assert kw["name"] == kw["executable"]  # the node name selects its section in the parameter files
        assert kw["namespace"] == (arguments.get("namespace") or None)
        files, (values,) = kw["parameters"][:-1], kw["parameters"][-1:]
        assert files[0] == str(ROOT / "params" / f"{kw['name']}.yaml")
        for f in files:
            assert Path(f).is_file(), f
        if arguments.get("task", "diagonal_maze") in ("diagonal_maze", "curvy_tunnel"):
            assert str(ROOT / "params" / "tasks" / f"{arguments.get('task', 'diagonal_maze')}.yaml") in files
        # every parameter the launch sets is one of the node's (config.resolve would refuse it otherwise)
        config.resolve(kw["name"], _schema(kw["name"]), files, values)
        assert type(kw["on_exit"]).__name__ == "Shutdown"
    if "seed" in arguments:
        assert all(n.kwargs["parameters"][-1]["seed"] == 3 for n in nodes)


def _schema(node: str):
    """The node's parameter schema (its module's SCHEMA, the trainer's TRAINER_SCHEMA)."""
    if node == "trainer":
        from skill_critic_ros.core.algo import TRAINER_SCHEMA

        return TRAINER_SCHEMA
    module = importlib.import_module(bringup.NODE_MODULES[node])
    return module.SCHEMA


@pytest.mark.parametrize("mode", ["train", "infer"])
def test_launch_and_bringup_give_the_nodes_the_same_parameters(launch_module, mode, tmp_path):
    ckpt = tmp_path / "checkpoint.pt"
    ckpt.write_bytes(b"x")
    launch_args = {"mode": mode, **({"checkpoint": str(ckpt)} if mode == "infer" else {})}
    _declared, nodes = generate(launch_module, **launch_args)
    argv = [mode] + (["--checkpoint", str(ckpt)] if mode == "infer" else [])
    plan = bringup.make_plan(bringup.parse_args(argv + ["--log-dir", str(tmp_path)]))
    assert [n.name for n in plan.nodes] == [n.kwargs["name"] for n in nodes]
    for n in nodes:
        launched = dict(n.kwargs["parameters"][-1])
        planned = dict(plan.node(n.kwargs["name"]).params)
        if mode == "infer" and n.kwargs["name"] == "sim_bridge":  # bring-up's own episode monitor reads state
            assert planned.pop("wait_for_subscribers") == launched.pop("wait_for_subscribers") + 1
        assert launched == planned, n.kwargs["name"]
        assert plan.files == [f for f in n.kwargs["parameters"][1:-1]]


def test_bad_arguments_are_refused(launch_module):
    with pytest.raises(RuntimeError, match="mode:=infer needs checkpoint"):
        generate(launch_module, mode="infer")
    with pytest.raises(RuntimeError, match="algo:=dqn"):
        generate(launch_module, algo="dqn")


def test_real_launch_description_if_launch_is_installed():
    launch = pytest.importorskip("launch", reason="ROS 2 launch is not on PyPI; runs in a ROS installation")
    if not hasattr(launch, "LaunchContext"):  # PyPI's unrelated 'launch' package
        pytest.skip("the installed 'launch' is not ROS 2 launch")
    pytest.importorskip("launch_ros")
    spec = importlib.util.spec_from_file_location("skill_critic_launch_real", LAUNCH_FILE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    ld = mod.generate_launch_description()
    context = launch.LaunchContext()
    for entity in ld.entities:
        if type(entity).__name__ == "DeclareLaunchArgument":
            entity.execute(context)
    opaque = [e for e in ld.entities if type(e).__name__ == "OpaqueFunction"][0]
    nodes = [a for a in opaque.execute(context) if type(a).__name__ == "Node"]
    assert {n.node_executable for n in nodes} <= set(executables())
