"""Simulation side of skill_critic_ros: environments (ROS-free) and the sim_bridge node."""
from sim_bridge.env_api import Env, EnvSpec

__all__ = ["Env", "EnvSpec"]
