# ll_policy: the low-level policy pi_a of the node graph (docs/TOPICS.md). Schema, descriptions and
# ranges: skill_critic_ros/nodes/ll_policy.py (SCHEMA); `ll_policy --help` lists them.
# algo, seed, skill_checkpoint, hl_policy_obs, ll_policy_obs, log_sigma_a, actor_hidden and
# reskill_residual_weight must be the trainer's (the same defaults as params/trainer.yaml).
ll_policy:
  ros__parameters:
    algo: skill_critic
    seed: 0
    skill_checkpoint: runs/pretrain/skills.pt
    checkpoint: ''                 # inference: a trainer/runner checkpoint.pt or a Stage 1 skills.pt
    wait_for_weights: true         # training: act only with the trainer's weights (false with 'checkpoint')
    deterministic: false           # true: the mean action (evaluation)
    mode: lockstep                 # lockstep (exact: waits for its skill and weights) | free_run (holds the skill)
    wait_for_subscribers: 2        # on 'action': sim_bridge and the trainer
    metrics_period: 1.0
    hl_policy_obs: all             # what pi_z reads: all | prior (the skill prior's own inputs)
    ll_policy_obs: all             # what pi_a reads: all | decoder (the decoder's own inputs)
    log_sigma_a: -3.0
    actor_hidden: [256, 256]
    reskill_residual_weight: 0.2
