# skill_selector: the high-level policy pi_z of the node graph (docs/TOPICS.md). Schema, descriptions and
# ranges: skill_critic_ros/nodes/policy_common.py (COMMON_SCHEMA); `skill_selector --help` lists them.
# algo, seed, skill_checkpoint, hl_policy_obs and ll_policy_obs must be the trainer's (the same defaults as params/trainer.yaml).
skill_selector:
  ros__parameters:
    algo: skill_critic
    seed: 0
    skill_checkpoint: runs/pretrain/skills.pt
    checkpoint: ''                 # inference: a trainer/runner checkpoint.pt or a Stage 1 skills.pt
    wait_for_weights: true         # training: act only with the trainer's weights (false with 'checkpoint')
    deterministic: false           # true: the mean skill (evaluation)
    mode: lockstep                 # lockstep (exact, waits for weights) | free_run (acts with what it holds)
    wait_for_subscribers: 2        # on 'skill': ll_policy and the trainer
    metrics_period: 1.0
    hl_policy_obs: all             # what pi_z reads: all | prior (the skill prior's own inputs)
    ll_policy_obs: all             # what pi_a reads: all | decoder (the decoder's own inputs)
