# Curvy Tunnel (paper Sec. IV-A): one winding tunnel, start south-west, goal north-east.
# `python -m skill_critic_ros.train_main --params-file params/tasks/curvy_tunnel.yaml`.
/**:
  ros__parameters:
    task: curvy_tunnel

trainer:
  ros__parameters:
    # The paper reports that the 'independent' Q^a ablation never finds the goal here
    # (compare with --set qa_target=independent); lengths as for diagonal_maze.
    total_steps: 100000
    hl_warmup_steps: 30000
    delta_a: 80.0
    delta_z: 1.0
    eval_interval: 20000
    checkpoint_interval: 20000
