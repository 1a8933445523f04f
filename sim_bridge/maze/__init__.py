"""MuJoCo point maze (ROS-free): layouts (layout.py), MJCF (mjcf.py), envs (env.py), demonstration
planner (planner.py) and plots (plot.py). Build envs with ``sim_bridge.make_env``."""
