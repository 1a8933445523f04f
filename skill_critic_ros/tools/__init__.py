"""Command-line tools (evaluation, inspection) built on the ROS-free core."""
