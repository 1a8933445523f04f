# Diagonal Maze (paper Sec. IV-A): start in the south-west corner, goal in the centre, staircase
# corridors. `python -m skill_critic_ros.train_main --params-file params/tasks/diagonal_maze.yaml`.
/**:
  ros__parameters:
    task: diagonal_maze

trainer:
  ros__parameters:
    # 50 episodes of 2000 steps (~5.5 min here); the HL warm-up covers the first 15 (paper: 1M of
    # several million env steps -- see params/trainer.yaml on scale).
    total_steps: 100000
    hl_warmup_steps: 30000
    delta_a: 80.0                 # reference maze values
    delta_z: 1.0
    eval_interval: 20000
    checkpoint_interval: 20000
