# Experiment "warmup": a diagnostic of the warm-up length on Diagonal Maze (issue 6's cause hunt), not one
# of the paper's figures. At the long budget (200k warm-up) Skill-Critic began its joint phase before any
# exploration success, and its LL had no reward to learn from (BENCHMARKS.md, "Reading the long budget").
# The paper's 1M-step warm-up ends with an HL that already reaches the goal. This variant keeps every
# other setting of the long budget and ends the warm-up at 300k instead, after seed 0's first success
# (SPiRL, bit-identical to Skill-Critic during the warm-up, first met the goal at 235k); the comparison
# is with SPiRL of the same seed at the same 400k steps (main, budget long). The delta_a variants test
# whether what follows depends on how far the LL may drift from the action prior (the default 80 nats is
# never reached, so alpha_a decays by dual descent; a target of 1 or 5 nats keeps the LL near the prior).
#
#   .venv/bin/python benchmarks/experiments.py run warmup --budget long --seeds 0 --workers 1
#   .venv/bin/python benchmarks/report.py --experiment warmup --budget long \
#       --extra-run benchmarks/results/main-long/runs/diagonal_maze/spirl_s0 \
#       --extra-run benchmarks/results/main-long/runs/diagonal_maze/skill_critic_s0
name: warmup
budgets_file: budgets.yaml
seeds: [0]
variants:
  - {name: skill_critic_warmup300k, task: diagonal_maze, algo: skill_critic, set: {hl_warmup_steps: 300000}}
  - {name: skill_critic_warmup300k_delta_a_5, task: diagonal_maze, algo: skill_critic,
     set: {hl_warmup_steps: 300000, delta_a: 5.0}}
  - {name: skill_critic_warmup300k_delta_a_1, task: diagonal_maze, algo: skill_critic,
     set: {hl_warmup_steps: 300000, delta_a: 1.0}}
