# Budgets of the maze experiments (benchmarks/experiments/{main,ablations}.yaml). Maze size and episode
# length are fixed by the task (params/tasks/<task>.yaml, 2000-step episodes as in the paper); a budget
# picks the Stage 1 data/epochs and the Stage 2 schedule. Keys under `trainer` are trainer parameters
# (params/trainer.yaml), under `collect_demos` / `pretrain` those of the Stage 1 commands.
#
# Paper (Sec. IV / reference code): 85k demonstration trajectories; on the mazes 1M env steps of HL
# warm-up (LL frozen at the decoder mean) followed by ~1M steps of joint fine-tuning (its curves run to
# several million). Measured here (params/trainer.yaml): ~300 env steps/s per core with the reference
# update ratio, i.e. ~1.9 h per 2M-step run; 30 runs of "main" on 2 cores ~ 28 h.
pilot:
  # ~2.5 % of the paper's steps: 25 episodes per run, the first 7.5 of them HL warm-up. Expect no
  # goal-reaching in the mazes at this scale (the paper's methods need ~1M steps); it exercises the
  # whole pipeline and shows the early learning curves, not the paper's result.
  collect_demos: {num_trajectories: 300, seed: 0, workers: 2}
  pretrain: {epochs: 10, seed: 0}
  trainer:
    total_steps: 50000
    hl_warmup_steps: 15000
    learning_starts: 5000
    eval_interval: 10000
    eval_episodes: 2
    checkpoint_interval: 10000
    log_interval: 1000
    progress_interval_s: 30.0
medium:
  # 10 % of the paper: 200k steps (100 episodes), 100k of them warm-up (the paper's 1:1 split).
  collect_demos: {num_trajectories: 5000, seed: 0, workers: 2}
  pretrain: {epochs: 10, seed: 0}
  trainer:
    total_steps: 200000
    hl_warmup_steps: 100000
    learning_starts: 5000
    eval_interval: 20000
    eval_episodes: 4
    checkpoint_interval: 20000
    log_interval: 2000
    progress_interval_s: 60.0
long:
  # 20 % of the paper, on medium's Stage 1: 400k steps, 200k of them warm-up (the 1:1 split). Made for
  # the Diagonal Maze question of the medium budget (BENCHMARKS.md): does the HL find the route to the
  # goal when it has twice the warm-up? Measured: 40 min (SPiRL) and 52 min (Skill-Critic) per run on one
  # core of a shared 2-core Intel Xeon (2026-12-17); 14-19 min and 19-26 min on the same model with
  # no other work, 2-4 runs at once (2026-12-18).
  stage1: medium
  trainer:
    total_steps: 400000
    hl_warmup_steps: 200000
    learning_starts: 5000
    eval_interval: 20000
    eval_episodes: 4
    checkpoint_interval: 20000
    log_interval: 2000
    progress_interval_s: 60.0
xlong:
  # 50 % of the paper's steps, on medium's Stage 1: 1M steps, 500k of them HL warm-up (the 1:1 split).
  # Made for issue 6's question after the long budget (BENCHMARKS.md, "Results: paired"): with the
  # warm-up 2.5x long's, does the HL learn the route before the joint phase starts, and is Skill-Critic
  # then above SPiRL? Estimated from long's rates: ~35 min (SPiRL) and ~50 min (Skill-Critic) per run
  # on one core of this Intel Xeon.
  stage1: medium
  trainer:
    total_steps: 1000000
    hl_warmup_steps: 500000
    learning_starts: 5000
    eval_interval: 25000
    eval_episodes: 4
    checkpoint_interval: 25000
    log_interval: 2500
    progress_interval_s: 60.0
full:
  # The paper's schedule: 1M HL warm-up + 1M joint steps, 85k demonstrations.
  collect_demos: {num_trajectories: 85000, seed: 0, workers: 2}
  pretrain: {epochs: 10, seed: 0}
  trainer:
    total_steps: 2000000
    hl_warmup_steps: 1000000
    learning_starts: 5000
    eval_interval: 50000
    eval_episodes: 4
    checkpoint_interval: 50000
    log_interval: 5000
    progress_interval_s: 120.0
xlong_data85k:
  # xlong's schedule on a Stage 1 with the paper's 85,000 demonstrations and medium's gradient steps
  # (10 x 10,368 = 103,680, about half an epoch of this data; 10 full epochs would take ~11 h here): the
  # skill prior then reaches the Diagonal Maze's goal from the start in 4.85 % of episodes, 10x the medium
  # build's 0.50 % (BENCHMARKS.md, "Results: a Stage 1 with the paper's 85k demonstrations"). Archived build:
  # --stage1-skills benchmarks/results/stage1-data85k-f16cb97d/skills.pt (collection ~21 min with 2 workers).
  collect_demos: {num_trajectories: 85000, seed: 0, workers: 2}
  pretrain: {epochs: 10, steps_per_epoch: 10368, seed: 0, num_threads: 2}
  trainer:
    total_steps: 1000000
    hl_warmup_steps: 500000
    learning_starts: 5000
    eval_interval: 25000
    eval_episodes: 4
    checkpoint_interval: 25000
    log_interval: 2500
    progress_interval_s: 60.0
