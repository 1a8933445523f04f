# Stage 1 evaluation -- defaults of `python -m skill_critic_ros.tools.eval_skills`.
# Schema with ranges: skill_critic_ros/tools/eval_skills.py.
eval_skills:
  ros__parameters:
    checkpoint: runs/pretrain/skills.pt
    dataset: ""                # "" = the dataset recorded in the checkpoint
    episodes: 20               # rollout episodes per policy (one fresh random maze each)
    episode_steps: 2000        # steps per rollout episode (the maze tasks' episode length)
    seed: 12345                # seeds of layouts, starts and skill sampling
    out: ""                    # "" = <checkpoint dir>/eval
    plot_episodes: 3           # mazes drawn as trajectories_<j>.png
    maze_min_size: 15          # random maze sides (cells, walls included), about the size of the Stage 2
    maze_max_size: 21          # mazes (diagonal 20x20, tunnel 18x17); 0 = env default (7 / 12)
    task: ""                   # "" = unseen random mazes; diagonal_maze / curvy_tunnel / a layout .txt:
                               # rollouts in that Stage 2 task from its start (what the HL warm-up starts from)
    contact_margin: 0.02       # wall contact: min range < particle radius + margin (m)
    reconstruction: true       # false: rollouts only (with a task, the dataset is then not needed)
    max_windows: 20000         # held-out windows used for the reconstruction error
    num_threads: 1
