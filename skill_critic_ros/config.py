"""Parameters: ROS-format YAML files are the single source of defaults (ROS-free).

Every executable owns a schema (names, types, descriptions, allowed ranges) in code and its default
values in ``params/<node_name>.yaml``::

    trainer:
      ros__parameters:
        batch_size: 256

Task overlays (``params/tasks/<task>.yaml``) may hold sections for several nodes, and a ``/**`` section
that applies to every node, exactly as ``--ros-args --params-file`` does in ROS 2. The same resolution
runs in plain CLIs (no rclpy) and in nodes, so both see identical values.
"""
from __future__ import annotations

import math
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

import yaml

PACKAGE = "skill_critic_ros"


class ParamError(ValueError):
    """A parameter is unknown, missing, of the wrong type or out of its allowed range."""


@dataclass(frozen=True)
class Param:
    """Schema entry of one parameter. The default value lives in the node's YAML file, not here."""

    name: str
    type: type  # int, float, str, bool or list
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple | None = None

    def allowed(self) -> str:
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.low is not None or self.high is not None:
            lo = "-inf" if self.low is None else repr(self.low)
            hi = "inf" if self.high is None else repr(self.high)
            return f"{self.type.__name__} in [{lo}, {hi}]"
        return self.type.__name__

    def check(self, value: Any, node_name: str) -> Any:
        """Return the value converted to the schema type, or raise ParamError naming the parameter."""
        where = f"{node_name}.{self.name}"
        v = value
        if self.type is float and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if self.type is bool and not isinstance(v, bool):
            raise ParamError(f"parameter '{where}' = {value!r}: expected bool")
        if self.type is int and (isinstance(v, bool) or not isinstance(v, int)):
            raise ParamError(f"parameter '{where}' = {value!r}: expected int ({self.allowed()})")
        if self.type is float and not isinstance(v, float):
            raise ParamError(f"parameter '{where}' = {value!r}: expected float ({self.allowed()})")
        if self.type is str and not isinstance(v, str):
            raise ParamError(f"parameter '{where}' = {value!r}: expected str ({self.allowed()})")
        if self.type is list and not isinstance(v, (list, tuple)):
            raise ParamError(f"parameter '{where}' = {value!r}: expected a list")
        if self.type is float and not math.isfinite(v):
            raise ParamError(f"parameter '{where}' = {value!r}: must be finite ({self.allowed()})")
        if self.choices is not None and v not in self.choices:
            raise ParamError(f"parameter '{where}' = {value!r}: allowed {self.allowed()}")
        if self.low is not None and v < self.low or self.high is not None and v > self.high:
            raise ParamError(f"parameter '{where}' = {value!r}: allowed {self.allowed()}")
        return list(v) if self.type is list else v


def params_dir() -> Path:
    """Directory of the parameter files that belong to the code being run.

    In order: ``$SKILL_CRITIC_PARAMS_DIR``; the source tree's ``params/`` when running from a checkout
    (or an editable install); ``<prefix>/share/skill_critic_ros/params`` of the prefix this package is
    installed in (pip or colcon: ``<prefix>/lib/pythonX.Y/site-packages/skill_critic_ros``); the ament
    index; ``sys.prefix``. The code's own prefix comes before the ament index so that another
    installation on AMENT_PREFIX_PATH cannot hand this code a parameter file of a different version.
    """
    env = os.environ.get("SKILL_CRITIC_PARAMS_DIR")
    if env:
        return Path(env)
    here = Path(__file__).resolve().parent  # .../skill_critic_ros
    candidates = []
    if (here.parent / "package.xml").is_file():  # a source checkout
        candidates.append(here.parent / "params")
    if here.parent.name in ("site-packages", "dist-packages") and len(here.parents) > 3:
        candidates.append(here.parents[3] / "share" / PACKAGE / "params")
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory(PACKAGE)) / "params")
    except Exception:  # ament_index_python missing or package not on AMENT_PREFIX_PATH: fall through
        pass
    candidates.append(Path(sys.prefix) / "share" / PACKAGE / "params")
    for c in candidates:
        if c.is_dir():
            return c
    raise FileNotFoundError(f"no params directory found (looked in {[str(c) for c in candidates]})")


def task_params_file(task: str) -> Path | None:
    """The overlay file of a named task (``params/tasks/<task>.yaml``), or None if there is none."""
    p = params_dir() / "tasks" / f"{task}.yaml"
    return p if p.is_file() else None


def _node_keys(node_name: str, namespace: str = "/") -> list[str]:
    ns = namespace.rstrip("/")
    full = f"{ns}/{node_name}"
    # Order matters: later keys override earlier ones (wildcard first, most specific last).
    return list(dict.fromkeys(["/**", node_name, full.lstrip("/"), full]))


def _sections(path: str | os.PathLike, node_name: str, namespace: str = "/") -> list[tuple[str, dict]]:
    """(section key, flattened parameters) of every section of one file that applies to the node, in
    increasing precedence (``/**`` first, the fully qualified name last)."""
    path = Path(path)
    try:
        with open(path) as f:
            doc = yaml.load(f, Loader=RosYamlLoader) or {}
    except OSError as e:
        raise ParamError(f"{path}: cannot read parameter file: {e}") from e
    except yaml.YAMLError as e:
        raise ParamError(f"{path}: not valid YAML: {e}") from e
    if not isinstance(doc, dict):
        raise ParamError(f"{path}: top level must be a mapping of node names")
    out = []
    for key in _node_keys(node_name, namespace):
        section = doc.get(key)
        if section is None:
            continue
        if not isinstance(section, dict) or "ros__parameters" not in section:
            raise ParamError(f"{path}: section '{key}' must contain 'ros__parameters'")
        params = section["ros__parameters"] or {}
        if not isinstance(params, dict):
            raise ParamError(f"{path}: '{key}.ros__parameters' must be a mapping")
        out.append((key, _flatten(params)))
    return out


def load_yaml_section(path: str | os.PathLike, node_name: str, namespace: str = "/") -> dict:
    """Parameters for ``node_name`` from one ROS-format YAML file ({} if the file has no such section)."""
    out: dict = {}
    for _key, params in _sections(path, node_name, namespace):
        out.update(params)
    return out


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, name + "."))
        else:
            out[name] = v
    return out


def defaults(node_name: str, schema: Sequence[Param]) -> dict:
    """Default values of ``node_name`` from ``params/<node_name>.yaml``; every schema entry must be there."""
    path = params_dir() / f"{node_name}.yaml"
    values = load_yaml_section(path, node_name)
    names = {p.name for p in schema}
    missing = sorted(names - values.keys())
    extra = sorted(values.keys() - names)
    if missing:
        raise ParamError(f"{path}: no default for {missing}")
    if extra:
        raise ParamError(f"{path}: unknown parameters {extra} (not in the schema of '{node_name}')")
    return values


# Parameters every rclpy node declares itself (rclpy applies them from --params-file / -p): a parameter
# file or override may set them for any node without being in that node's schema.
ROS_BUILTIN_PARAMS = ("use_sim_time", "start_type_description_service")


def is_ros_builtin(name: str) -> bool:
    return name in ROS_BUILTIN_PARAMS or name.startswith("qos_overrides.")


def resolve(
    node_name: str,
    schema: Sequence[Param],
    files: Iterable[str | os.PathLike] = (),
    overrides: dict | None = None,
    namespace: str = "/",
    ignore_unknown_in_files: bool = True,
    section_name: str | None = None,
) -> dict:
    """Defaults, then each parameter file (in order), then explicit overrides; validated against schema.

    Parameter files may hold parameters of other nodes under ``/**``; those unknown to this node are
    ignored unless ``ignore_unknown_in_files`` is False. An unknown parameter in a section that names
    this node is always an error (a typo must not be silently ignored), as is an unknown explicit
    override. rclpy's own parameters (``use_sim_time``, ``qos_overrides.*``) are never errors.
    ``section_name`` is the node's name in parameter files if it differs from ``node_name`` (a node
    renamed with ``-r __node:=...``); the defaults always come from ``params/<node_name>.yaml``.
    """
    by_name = {p.name: p for p in schema}
    values = defaults(node_name, schema)
    for f in files:
        for key, section in _sections(f, section_name or node_name, namespace):
            for k, v in section.items():
                if k in by_name:
                    values[k] = v
                elif is_ros_builtin(k):
                    continue
                elif key != "/**" or not ignore_unknown_in_files:
                    raise ParamError(f"{f}: unknown parameter '{node_name}.{k}' in section '{key}' "
                                     f"(known: {sorted(by_name)})")
    for k, v in (overrides or {}).items():
        if is_ros_builtin(k):
            continue
        if k not in by_name:
            raise ParamError(f"unknown parameter '{node_name}.{k}' (known: {sorted(by_name)})")
        values[k] = v
    return validate(node_name, schema, values)


def validate(node_name: str, schema: Sequence[Param], values: dict) -> dict:
    return {p.name: p.check(values[p.name], node_name) for p in schema}


class RosYamlLoader(yaml.SafeLoader):
    """SafeLoader that reads numbers the way ROS does: PyYAML follows YAML 1.1, where ``1e-3`` (no dot)
    is a string; ROS's parameter parser (and YAML 1.2) read it as a float."""


RosYamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+$"), list("-+0123456789."))


def parse_value(text: str) -> Any:
    """Parse a command-line value the way ROS does (YAML scalar rules: 1 -> int, 1.0 and 1e-3 -> float,
    true -> bool, anything else -> str)."""
    try:
        return yaml.load(text, Loader=RosYamlLoader)
    except yaml.YAMLError:
        return text


def parse_ros_args(argv: Sequence[str]) -> tuple[list[str], dict, list[str]]:
    """Split argv into (params files, -p overrides, remaining args).

    Understands both the ROS form (``--ros-args --params-file F -p name:=value``) and plain
    ``--params-file F`` / ``--set name=value`` flags, so CLIs and nodes accept the same spellings.
    """
    files: list[str] = []
    overrides: dict = {}
    rest: list[str] = []
    it = iter(argv)
    in_ros = False
    for a in it:
        if a == "--ros-args":
            in_ros = True
        elif a == "--":
            in_ros = False
        elif a == "--params-file":
            files.append(_next(it, a))
        elif a in ("-p", "--param") and in_ros:
            name, sep, val = _next(it, a).partition(":=")
            if not sep:
                raise ParamError(f"-p expects name:=value, got {name!r}")
            overrides[name] = parse_value(val)
        elif a == "--set":
            name, sep, val = _next(it, a).partition("=")
            if not sep:
                raise ParamError(f"--set expects name=value, got {name!r}")
            overrides[name] = parse_value(val)
        elif in_ros and a in ("-r", "--remap", "--log-level", "-e", "--enclave"):
            _next(it, a)  # ROS-only arguments: rclpy handles them in nodes
        else:
            rest.append(a)
    return files, overrides, rest


def _next(it, flag: str) -> str:
    try:
        return next(it)
    except StopIteration:
        raise ParamError(f"{flag} expects a value") from None
