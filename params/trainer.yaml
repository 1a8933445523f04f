# Stage 2 (hierarchical fine-tuning and the baselines) -- defaults of the trainer node and of
# `python -m skill_critic_ros.train_main`. Schema with descriptions and ranges:
# skill_critic_ros/core/algo.py (TRAINER_SCHEMA); `python -m skill_critic_ros.train_main --help`.
#
# Scale. The paper trains for millions of env steps (1M of them HL warm-up on the mazes); here one
# gradient update (256x256 critics, batch 256, one core) costs 7-14 ms and the whole demo pipeline gets
# ~10 minutes. So the schedule keeps the paper's STRUCTURE -- HL warm-up with the LL frozen at the
# decoder mean, then joint training; the reference code's ~1 HL and ~1 LL gradient step per H = 10 env
# steps -- and shrinks its LENGTH. Measured on this 2-core machine (benchmarks/bench_updates.py,
# diagonal_maze, skill_critic): ~3000 env steps/s collecting, ~300 env steps/s with this schedule, so
# 100k env steps (50 maze episodes of 2000 steps) take ~5.5 minutes. That is a few % of the paper's
# budget: a 60k-step skill_critic run on diagonal_maze (candidate Stage 1 prior) had not reached the
# goal yet, as expected from the paper's curves (millions of steps). Raise total_steps and
# hl_warmup_steps for real experiments (paper: 1M warm-up).
trainer:
  ros__parameters:
    task: diagonal_maze
    algo: skill_critic                # skill_critic | spirl | reskill | sac | bc_sac
    seed: 0
    skill_checkpoint: runs/pretrain/skills.pt   # written by pretrain (one prior for every maze task)
    dataset: data/demos.h5            # bc_sac only: the Stage 1 demonstrations
    max_episode_steps: 0              # 0 = the task's own limit (2000 for the mazes, as in the paper)

    # --- schedule (Alg. 1) ----------------------------------------------------------------------
    total_steps: 100000
    hl_warmup_steps: 30000            # paper: 1M on the mazes; LL frozen at the decoder mean until then
    ll_policy_delay_steps: 0          # skill_critic: Q^a alone learns this long after the warm-up (0 = Alg. 1;
                                      # a diagnostic: the LL policy then starts on a fitted critic)
    learning_starts: 5000             # 2.5 maze episodes with the initial (prior) policies, then updates
    hl_updates_per_skill: 1.0         # reference: one HL step per skill (H env steps)
    ll_updates_per_step: 0.1          # reference: one LL step per H env steps
    policy_sync_interval: 100         # acting policies take the learner's weights every 100 env steps (a lag
                                      # of ~10 updates per level; lets the node graph ship weights rarely)
    batch_size_hl: 256
    batch_size_ll: 256
    replay_size_hl: 100000            # paper/reference sizes
    replay_size_ll: 500000

    # --- optimisation (reference values) --------------------------------------------------------
    lr_actor: 0.0003
    lr_critic: 0.0003
    lr_alpha: 0.0003
    gamma: 0.99                       # per env step (low-MDP)
    gamma_z: 0.99                     # per skill (high-MDP), Table I
    tau: 0.005
    critic_hidden: [256, 256]
    actor_hidden: [256, 256]          # flat SAC actor, ReSkill residual

    # --- regularisation and ablations -----------------------------------------------------------
    alpha_z_init: 1.0
    alpha_a_init: 1.0
    delta_z: 1.0                      # reference maze value
    delta_a: 80.0                     # reference maze value (paper ablation: larger -> more reward)
    log_sigma_a: -3.0                 # paper ablation: -3 best (-5 over-constrains, -1 forgets skills)
    qa_target: skill_critic           # independent = eq. Qatau for every step (ablation)
    ll_prior: action_prior            # uniform = SAC entropy instead of the KL to the action prior
    arrival_regulariser: hl           # eq. Qat as printed (alpha_z KL_z); ll = reference code (alpha_a KL_a)
    hl_policy_obs: all                # pi_z reads every observation (the prior widened, zero weights on the rest);
                                      # prior = only the skill prior's agent-centric inputs, as the reference code
    hl_critic_obs: all                # what Q^z reads: all | agent_centric | labels, e.g. pos_x,pos_y,vel_x,vel_y
                                      # (the reference code's HL critic reads the state, not the image)
    ll_policy_obs: all                # skill_critic's pi_a reads every observation (the decoder widened, zero weights
                                      # on the rest); decoder = only the decoder's own inputs, as the reference code
    ll_critic_obs: all                # what Q^a reads besides z, k, a: all | agent_centric | labels (the reference
                                      # code's LL critic reads the state, pos_x,pos_y,vel_x,vel_y, not the image)
    max_step_reward: 0.0              # > 0: clip Bellman targets at the largest achievable return (a diagnostic,
                                      # not in the paper; the mazes pay at most 1 per step)
    target_entropy_per_dim: -1.0      # SAC's -|A| (sac, bc_sac, reskill residual, ll_prior=uniform)
    reskill_residual_weight: 0.2
    bc_steps: 5000                    # bc_sac: behaviour cloning before SAC (~3 ms a step: ~15 s here)

    # --- evaluation, logging, checkpoints -------------------------------------------------------
    run_dir: runs/{task}/{algo}_s{seed}
    resume: false
    eval_interval: 20000              # deterministic policies on a separate env instance
    eval_episodes: 2                  # 2 x 2000 steps ~ 2 s per evaluation
    checkpoint_interval: 20000
    checkpoint_replay: true           # needed for an exact resume (~25 MB per 100k steps)
    warmup_checkpoint: false          # skill_critic: keep checkpoint_warmup.pt from the end of the warm-up, so
                                      # variants can fork there (train_main --fork-from; the paper's ablations
                                      # all continue one warm-up), and SPiRL can continue it
    log_interval: 1000
    progress_interval_s: 10.0
    tensorboard: true
    num_threads: 1                    # one core for the learner (the machine has 2; env and nodes use the other)
    join_timeout: 2.0                 # trainer node only: wait for a tick's state/skill/action this long
    metrics_period: 1.0               # trainer node only: s between counter messages on 'metrics' (0 = off)
