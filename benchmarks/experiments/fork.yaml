# Experiment "fork": the cause hunt of issue 6 at one shared warm-up per seed (Diagonal Maze, budget long).
# The source is the warm-up diagnostic's Skill-Critic (warmup.yaml: 300k HL warm-up, so the joint phase
# starts after the first successes); it keeps its warm-up checkpoint, and every other variant forks there
# (`fork_from`; train_main --fork-from): the same HL, replay and episode at step 300k, a new LL learner
# with one setting changed. The paper runs its ablations the same way ("all methods use N_HL-warm-up = 1M,
# then are trained via Skill-Critic with the specified hyperparameter").
#
#   .venv/bin/python benchmarks/experiments.py run fork --budget long --workers 2
#   .venv/bin/python benchmarks/experiments.py run fork --budget long --seeds 3 4 --variants sc_fork_ll_frozen
#   .venv/bin/python benchmarks/experiments.py run main --budget long --seeds 3 4 --tasks diagonal_maze --variants spirl
#   .venv/bin/python benchmarks/report.py --experiment fork --budget long --extra-pipeline in-process \
#       --extra-run benchmarks/results/main-long/runs/diagonal_maze/spirl_s0 ...   (SPiRL of each seed)
# Run on 2026-12-18: every variant on seeds 0 and 2; on seed 1 the source and the control only (no run of
# seed 1 met the goal after the fork); on seeds 3 and 4 the source and the control, against SPiRL.
name: fork
budgets_file: budgets.yaml
seeds: [0, 1, 2]
variants:
  - {name: skill_critic_warmup300k, task: diagonal_maze, algo: skill_critic,
     set: {hl_warmup_steps: 300000, warmup_checkpoint: true}}
  # H1: Q^a starts from random weights at the fork while pi_a is updated from the first LL step; its
  # values lag Q^z for tens of thousands of steps (warm-up diagnostic: ll/q 15 vs hl/q 38 at 310k).
  # Here Q^a alone learns for 20k / 50k env steps (2k / 5k updates) before pi_a and alpha_a do.
  - {name: sc_fork_ll_policy_delay_20k, task: diagonal_maze, algo: skill_critic, fork_from: skill_critic_warmup300k,
     set: {hl_warmup_steps: 300000, ll_policy_delay_steps: 20000}}
  - {name: sc_fork_ll_policy_delay_50k, task: diagonal_maze, algo: skill_critic, fork_from: skill_critic_warmup300k,
     set: {hl_warmup_steps: 300000, ll_policy_delay_steps: 50000}}
  # H2: the eq. Qat regulariser. The reference code subtracts alpha_a KL_a at s' (arrival_regulariser: ll)
  # where the paper prints alpha_z KL_z; with the HL far from its prior (KL_z ~ 40 nats at alpha_z ~ 0.01
  # at 300k) the two differ.
  - {name: sc_fork_arrival_ll, task: diagonal_maze, algo: skill_critic, fork_from: skill_critic_warmup300k,
     set: {hl_warmup_steps: 300000, arrival_regulariser: ll}}
  # H3: how far the LL may drift (delta_a 1 instead of 80). At seed 0 this is warmup.yaml's
  # skill_critic_warmup300k_delta_a_1 made as a fork: the two must agree bit for bit.
  - {name: sc_fork_delta_a_1, task: diagonal_maze, algo: skill_critic, fork_from: skill_critic_warmup300k,
     set: {hl_warmup_steps: 300000, delta_a: 1.0}}
  # Control: the LL policy is never trained (Q^a learns, pi_a stays the decoder with sigma_a noise). How
  # far chance alone -- the LL's exploration noise and what follows from it -- moves the outcome away
  # from SPiRL's run of the same seed, which continues the same warm-up with the decoder mean.
  - {name: sc_fork_ll_frozen, task: diagonal_maze, algo: skill_critic, fork_from: skill_critic_warmup300k,
     set: {hl_warmup_steps: 300000, ll_policy_delay_steps: 100000}}
