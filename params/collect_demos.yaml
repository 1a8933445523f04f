# collect_demos: right-angle planner demonstrations in random mazes (sim_bridge/demos.py).
# The paper uses 85000 trajectories: collect_demos --num-trajectories 85000 --out data/demos_85k.h5
collect_demos:
  ros__parameters:
    num_trajectories: 300        # quick demo run; scales to 85000
    out: data/demos.h5
    seed: 0
    workers: 2
    max_steps: 1500              # step limit of one trajectory
    end_radius: 0.3              # success: within this distance (m) of the goal cell centre
    drop_failed: false           # keep failures (flagged in 'success') so the file has num_trajectories
    progress: true
    goal_radius: 1.0             # env reward radius (the reward stored with each step)
    start_noise: 0.1             # D4RL: uniform +-0.1 m position, N(0, 0.1) m/s velocity
    maze:
      min_size: 7                # sides of the random layouts, enclosing walls included
      max_size: 12
      loop_prob: 0.15
      open_prob: 0.08
      min_start_goal_dist: 5
    tracker:
      max_speed: 3.0
      kp: 6.0
      lateral_kp: 6.0
      kv: 1.0
      switch_dist: 0.3
      action_noise: 0.1
