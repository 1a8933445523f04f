# Curvy Tunnel (paper Sec. IV-A): one winding tunnel, start south-west, goal north-east.
# `python -m skill_critic_ros.train_main --params-file params/tasks/curvy_tunnel.yaml`.
/**:
  ros__parameters:
    task: curvy_tunnel

trainer:
  ros__parameters:
    # The tunnel needs path planning from the HL and is where the 'independent' Q^a ablation fails
    # (compare with --set qa_target=independent).
    total_steps: 150000
    hl_warmup_steps: 50000
    delta_a: 80.0
    delta_z: 1.0
    eval_interval: 25000
    checkpoint_interval: 25000
