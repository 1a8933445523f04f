# Diagonal Maze (paper Sec. IV-A): start in the south-west corner, goal in the centre, staircase
# corridors. `python -m skill_critic_ros.train_main --params-file params/tasks/diagonal_maze.yaml`.
/**:
  ros__parameters:
    task: diagonal_maze

trainer:
  ros__parameters:
    # 75 episodes of 2000 steps; the HL warm-up covers the first 25 (paper: 1M of several million).
    total_steps: 150000
    hl_warmup_steps: 50000
    delta_a: 80.0                 # reference maze values
    delta_z: 1.0
    eval_interval: 25000
    checkpoint_interval: 25000
