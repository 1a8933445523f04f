"""Simulation side of skill_critic_ros: environments (ROS-free) and the sim_bridge node."""
from sim_bridge.env_api import Env, EnvSpec
from sim_bridge.registry import list_tasks, make_env

__all__ = ["Env", "EnvSpec", "make_env", "list_tasks"]
