# skill_critic_demo: the whole pipeline in ~10 minutes on 2 cores (skill_critic_ros/demo.py, SCHEMA).
# The `demo` section holds the demo's own parameters; the `trainer` section is the Stage 2 budget, passed
# to every node of the graph as a parameter file after the task overlay (only the trainer reads it).
demo:
  ros__parameters:
    out: runs/demo               # data/, pretrain/, stage2/, infer/, plots/
    task: diagonal_maze          # a built-in maze layout
    algo: skill_critic
    infer_episodes: 1            # episodes of the deployed policy (one maze episode = 2000 steps)

trainer:
  ros__parameters:
    # Budget of the graph run (the task overlay's lengths, shortened to fit the ten minutes).
    total_steps: 60000           # 30 maze episodes of 2000 steps
    hl_warmup_steps: 20000       # LL frozen at the decoder mean for the first 10 episodes
    eval_interval: 20000
    eval_episodes: 2
    checkpoint_interval: 20000
