# Experiment "ablations" (paper Sec. IV-C, Fig. 5/6) on the paper's tasks, same budgets as "main"
# (budgets.yaml) and the same shared Stage 1 checkpoint.
#
#   .venv/bin/python benchmarks/experiments.py run ablations --budget pilot --workers 2
#   .venv/bin/python benchmarks/report.py --experiment ablations --budget pilot
#
# Every variant is skill_critic with the task's defaults (params/tasks/<task>.yaml: delta_a 80,
# log_sigma_a -3, action prior, qa_target skill_critic) plus the overrides in `set`.
name: ablations
budgets_file: budgets.yaml
seeds: [0, 1, 2]
variants:
  # Q^a target at skill boundaries: eq. Qat (Skill-Critic) vs eq. Qatau at every step ("independent").
  # Paper: the independent target never finds the goal in Curvy Tunnel.
  - {name: skill_critic, task: curvy_tunnel, algo: skill_critic}
  - {name: qa_independent, task: curvy_tunnel, algo: skill_critic, set: {qa_target: independent}}
  # LL regulariser: KL to the action prior (default) vs SAC entropy ("uniform" prior).
  - {name: skill_critic, task: diagonal_maze, algo: skill_critic}
  - {name: ll_prior_uniform, task: diagonal_maze, algo: skill_critic, set: {ll_prior: uniform}}
  # Action-prior variance: paper -3 best, -5 over-constrains, -1 forgets the skills. (-3 = skill_critic.)
  - {name: log_sigma_a_m1, task: diagonal_maze, algo: skill_critic, set: {log_sigma_a: -1.0}}
  - {name: log_sigma_a_m5, task: diagonal_maze, algo: skill_critic, set: {log_sigma_a: -5.0}}
  # LL divergence target delta_a: reference 80 (= skill_critic) vs a tighter 20 (paper: larger -> more reward).
  - {name: delta_a_20, task: diagonal_maze, algo: skill_critic, set: {delta_a: 20.0}}
  # The same three LL ablations on Curvy Tunnel, the task on which Skill-Critic reaches the goal at the
  # pilot and medium budgets (on diagonal_maze no variant does, so there they cannot differ; BENCHMARKS.md).
  - {name: ll_prior_uniform, task: curvy_tunnel, algo: skill_critic, set: {ll_prior: uniform}}
  - {name: log_sigma_a_m1, task: curvy_tunnel, algo: skill_critic, set: {log_sigma_a: -1.0}}
  - {name: log_sigma_a_m5, task: curvy_tunnel, algo: skill_critic, set: {log_sigma_a: -5.0}}
  - {name: delta_a_20, task: curvy_tunnel, algo: skill_critic, set: {delta_a: 20.0}}
