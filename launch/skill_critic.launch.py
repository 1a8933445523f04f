"""The Skill-Critic node graph for ``ros2 launch`` (the pip-only equivalent: ``skill_critic_bringup``).

    ros2 launch skill_critic_ros skill_critic.launch.py task:=diagonal_maze algo:=skill_critic
    ros2 launch skill_critic_ros skill_critic.launch.py mode:=infer \
        checkpoint:=runs/diagonal_maze/skill_critic_s0/checkpoint.pt
    ros2 launch skill_critic_ros skill_critic.launch.py task:=gym:Pendulum-v1 skill_checkpoint:=pendulum_skills.pt

mode:=train (default): sim_bridge with the step gate, skill_selector (hierarchical algorithms), ll_policy
and trainer; the launch ends when the trainer has trained ``total_steps`` env steps and exits.
mode:=infer: the policy nodes act from ``checkpoint`` (policy means) without a trainer.
A ``gym:<id>`` task is served by gym_bridge instead of sim_bridge. Any node exiting ends the launch.
Unlike skill_critic_bringup, ``ros2 launch`` signals every node at once when it ends, and the Fast DDS of
the Jazzy wheels can then hang a node in its participant's deletion (README, Known limitations).

Parameters, in increasing precedence, exactly as skill_critic_bringup passes them: the node's defaults
``share/skill_critic_ros/params/<node>.yaml``, the task overlay ``params/tasks/<task>.yaml`` if there is
one, the ``params_file`` argument, then what the mode sets (task, algo, gate, start-up counts).
"""
from __future__ import annotations

import os

import yaml
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction, Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = "skill_critic_ros"
HIERARCHICAL = ("skill_critic", "spirl", "reskill")
ALGOS = HIERARCHICAL + ("sac", "bc_sac")
GYM_PREFIX = "gym:"

ARGUMENTS = (
    ("task", "diagonal_maze", "task: a maze name, a layout .txt path or gym:<Gymnasium id>"),
    ("algo", "skill_critic", "algorithm: " + ", ".join(ALGOS)),
    ("mode", "train", "train (four nodes, step gate on) or infer (act from 'checkpoint', no trainer)"),
    ("params_file", "", "extra ROS parameter file for every node (after the task overlay)"),
    ("skill_checkpoint", "", "Stage 1 checkpoint of the trainer and policy nodes ('' = their default)"),
    ("checkpoint", "", "infer: the trainer checkpoint.pt (or a Stage 1 skills.pt) the policies act from"),
    ("seed", "", "seed of every node ('' = their defaults)"),
    ("namespace", "", "ROS namespace of the whole graph"),
)


def _node_params(share: str, node: str) -> set[str]:
    """Parameter names of ``node`` from its defaults file (the single source of defaults)."""
    with open(os.path.join(share, "params", f"{node}.yaml")) as f:
        doc = yaml.safe_load(f) or {}
    return set((doc.get(node) or {}).get("ros__parameters") or {})


def _graph(context, *_args, **_kwargs):
    """The nodes of the chosen mode (an OpaqueFunction: the node set depends on the arguments)."""
    arg = {name: LaunchConfiguration(name).perform(context) for name, _d, _h in ARGUMENTS}
    mode, algo, task = arg["mode"], arg["algo"], arg["task"]
    if mode not in ("train", "infer"):
        raise RuntimeError(f"launch argument mode:={mode}: allowed train, infer")
    if algo not in ALGOS:
        raise RuntimeError(f"launch argument algo:={algo}: allowed {', '.join(ALGOS)}")
    if mode == "infer" and not arg["checkpoint"]:
        raise RuntimeError("mode:=infer needs checkpoint:=<trainer checkpoint.pt>")
    share = get_package_share_directory(PACKAGE)
    overlay = os.path.join(share, "params", "tasks", f"{task}.yaml")
    files = [overlay] if os.path.isfile(overlay) else []
    if arg["params_file"]:
        files.append(arg["params_file"])

    sim = "gym_bridge" if task.startswith(GYM_PREFIX) else "sim_bridge"
    policies = (["skill_selector"] if algo in HIERARCHICAL else []) + ["ll_policy"]
    names = [sim, *policies, *(["trainer"] if mode == "train" else [])]
    mode_params: dict[str, dict] = {n: {} for n in names}
    mode_params[sim].update({"env_id": task[len(GYM_PREFIX):]} if sim == "gym_bridge" else {"task": task})
    # tick 0 once everyone who acts on or learns from it subscribed (infer: the policies only)
    mode_params[sim]["wait_for_subscribers"] = len(policies) + (1 if mode == "train" else 0)
    mode_params[sim]["step_gate"] = mode == "train"
    if mode == "train":
        mode_params[sim]["episode_seeds"] = "derived"  # the in-process runner's episodes
        mode_params["trainer"].update(task=task, algo=algo)
    for n in policies:
        mode_params[n]["algo"] = algo
        if mode == "infer":
            mode_params[n].update(checkpoint=arg["checkpoint"], wait_for_weights=False, deterministic=True)
    if mode == "infer":  # no trainer: the skill's reader is ll_policy, the action's the simulation
        for n in policies:
            mode_params[n]["wait_for_subscribers"] = 1
    for name in ("skill_checkpoint", "seed"):
        if arg[name]:
            value = int(arg[name]) if name == "seed" else arg[name]
            for n in names:
                if name in _node_params(share, n):
                    mode_params[n][name] = value

    actions = [LogInfo(msg=f"skill_critic: {mode} {task} {algo}: {', '.join(names)}; parameter files "
                           f"{files or '-'}")]
    for n in names:
        actions.append(Node(
            package=PACKAGE,
            executable=n,
            name=n,
            namespace=arg["namespace"] or None,
            output="screen",
            parameters=[os.path.join(share, "params", f"{n}.yaml"), *files, mode_params[n]],
            # a node that exits ends the launch: the trainer when it is done, any node that crashed
            on_exit=Shutdown(reason=f"{n} exited"),
        ))
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text) for name, default, text in ARGUMENTS),
        OpaqueFunction(function=_graph),
    ])
