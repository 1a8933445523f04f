"""Ament layout of a plain (non-editable) pip install and of a colcon build, resolved like ``ros2 run``.

``ros2 run skill_critic_ros <exe>`` does ``get_package_prefix('skill_critic_ros')`` on AMENT_PREFIX_PATH and
runs ``<prefix>/lib/skill_critic_ros/<exe>``. Both installs are made from a clean copy of the package
sources (what an sdist holds), so stale build output in the checkout cannot hide a missing file.
"""
from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import rclpy
from ament_index_python.packages import get_package_prefix, get_package_share_directory
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from msgs_py import qos, topics
from msgs_py import state as state_msg
from ros_helpers import ROOT, Child, ros_session, spin_until

PACKAGE = "skill_critic_ros"
PY = f"python{sys.version_info.major}.{sys.version_info.minor}"
SOURCES = ["setup.py", "setup.cfg", "package.xml", "requirements.txt", "resource", "params", "launch",
           "msgs_py", "sim_bridge", "skill_critic_ros"]


def executables() -> dict[str, str]:
    """The EXECUTABLES dict of setup.py, read without running setup.py."""
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "EXECUTABLES" for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError("setup.py has no EXECUTABLES dict")


EXES = sorted(executables())


def _copy_sources(dst: Path) -> Path:
    dst.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in SOURCES:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dst / name, ignore=ignore)
        elif src.exists():
            shutil.copy2(src, dst / name)
    return dst


def _run(cmd, cwd, timeout=300, env=None):
    r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"{cmd} failed ({r.returncode}):\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


@pytest.fixture(scope="module")
def prefixes(tmp_path_factory) -> dict[str, Path]:
    """{'pip': prefix, 'colcon': prefix} of the two installations."""
    base = tmp_path_factory.mktemp("ament")
    own_scripts = [Path(sys.executable).parent / exe for exe in EXES]
    installed_here = [p for p in own_scripts if p.exists()]  # this environment's own install (make install)
    # 1. plain pip install (non-editable, no dependencies: they are in the venv). --ignore-installed:
    #    without it pip first UNINSTALLS the package from this environment, then installs into --prefix
    pip_src = _copy_sources(base / "pip_src")
    pip_prefix = base / "pip_prefix"
    _run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "--no-compile",
          "--ignore-installed", "--prefix", str(pip_prefix), str(pip_src)], cwd=base)
    # 2. colcon build (requirements-test.txt pins colcon-common-extensions)
    colcon = Path(sys.executable).parent / "colcon"
    assert colcon.exists(), f"{colcon} missing: pip install -r requirements-test.txt"
    ws = base / "ws"
    _copy_sources(ws / "src" / PACKAGE)
    _run([str(colcon), "--log-base", str(ws / "log"), "build", "--base-paths", str(ws / "src"),
          "--build-base", str(ws / "build"), "--install-base", str(ws / "install"),
          "--packages-select", PACKAGE], cwd=ws)
    gone = [p.name for p in installed_here if not p.exists()]
    assert not gone, f"installing elsewhere removed this environment's own executables: {gone}"
    return {"pip": pip_prefix, "colcon": ws / "install" / PACKAGE}


def child_env(prefix: Path) -> dict:
    """Environment of a sourced installation: the prefix on AMENT_PREFIX_PATH and PYTHONPATH, the venv's
    interpreter first on PATH (a --prefix install has no python of its own)."""
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = str(prefix)
    env["PYTHONPATH"] = str(prefix / "lib" / PY / "site-packages")
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    return env


def resolve_like_ros2run(prefix: Path, exe: str, monkeypatch) -> Path:
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    found = Path(get_package_prefix(PACKAGE))
    assert found == prefix
    return found / "lib" / PACKAGE / exe


@pytest.mark.parametrize("installer", ["pip", "colcon"])
def test_layout_files(prefixes, installer, monkeypatch):
    prefix = prefixes[installer]
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE).is_file()
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    share = Path(get_package_share_directory(PACKAGE))
    assert share == prefix / "share" / PACKAGE and (share / "package.xml").is_file()
    expected = [p.relative_to(ROOT) for pattern in ("params/*.yaml", "params/tasks/*.yaml", "launch/*.py")
                for p in sorted(ROOT.glob(pattern))]
    assert any(str(p).startswith("params/tasks/") for p in expected), "no task overlays in params/tasks/"
    missing = [str(p) for p in expected if not (share / p).is_file()]
    assert not missing, f"not installed under {share}: {missing}"
    site = prefix / "lib" / PY / "site-packages"
    for layout in (ROOT / "sim_bridge" / "maze" / "layouts").glob("*.txt"):  # package data
        assert (site / "sim_bridge" / "maze" / "layouts" / layout.name).is_file()


@pytest.mark.parametrize("installer", ["pip", "colcon"])
@pytest.mark.parametrize("exe", EXES)
def test_executable_resolves_and_starts(prefixes, installer, exe, monkeypatch, tmp_path):
    path = resolve_like_ros2run(prefixes[installer], exe, monkeypatch)
    assert path.is_file(), f"{path} missing"
    assert os.access(path, os.X_OK), f"{path} is not executable (mode {oct(path.stat().st_mode)})"
    r = subprocess.run([str(path), "--help"], cwd=tmp_path, env=child_env(prefixes[installer]),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, f"{path} --help: {r.returncode}\n{r.stdout}\n{r.stderr}"
    assert r.stdout.strip(), f"{path} --help printed nothing"


@pytest.mark.parametrize("installer", ["pip", "colcon"])
def test_installed_code_uses_installed_params(prefixes, installer, tmp_path):
    prefix = prefixes[installer]
    r = _run([sys.executable, "-c", "import sim_bridge, skill_critic_ros.config as c; "
              "print(sim_bridge.__file__); print(c.params_dir())"], cwd=tmp_path, env=child_env(prefix))
    module_file, params = r.stdout.split()
    assert Path(module_file).is_relative_to(prefix), module_file  # the installed copy, not the checkout
    assert Path(params) == prefix / "share" / PACKAGE / "params"


@pytest.mark.parametrize("installer", ["pip", "colcon"])
def test_installed_sim_bridge_serves_states_and_stops_on_sigint(prefixes, installer, monkeypatch, tmp_path):
    path = resolve_like_ros2run(prefixes[installer], "sim_bridge", monkeypatch)
    child = Child([str(path), "--ros-args", "-p", "action_timeout:=0.05"], tmp_path / "sim.log",
                  env=child_env(prefixes[installer]), cwd=tmp_path)
    ticks: list[int] = []
    try:
        child.wait_for_output("up, mode=", 60)
        with ros_session() as ctx:
            node = rclpy.create_node(f"layout_probe_{installer}", context=ctx)
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            node.create_subscription(JointState, topics.STATE, lambda m: ticks.append(state_msg.decode(m).tick),
                                     qos.STATE)
            try:
                spin_until(ex, lambda: len(ticks) >= 3, 60, "states from the installed sim_bridge", child)
            finally:
                ex.shutdown(timeout_sec=0.0)
                node.destroy_node()
    finally:
        rc = child.stop()
    assert rc == 0, child.log
    assert ticks[:3] == [0, 1, 2] and "up, mode=lockstep" in child.log
    assert not [line for line in child.log.splitlines() if line.startswith(("[FATAL]", "[ERROR]", "Traceback"))], \
        child.log  # a clean SIGINT shutdown logs no error
