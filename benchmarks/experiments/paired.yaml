# Experiment "paired": the main comparison of issue 6 on Diagonal Maze, Skill-Critic against SPiRL, with
# both methods continuing ONE warm-up per seed. Skill-Critic's warm-up is SPiRL's bit for bit (BENCHMARKS.md,
# "Paired runs"), so SPiRL forks from Skill-Critic's warm-up checkpoint (train_main --fork-from; the fork
# continues with the HL alone and the LL at the decoder mean, exactly as a SPiRL run from step 0 does,
# tests/test_stage2_runner.py) and the two differ only in what follows the warm-up.
#
#   .venv/bin/python benchmarks/experiments.py run paired --budget xlong --workers 2
#   .venv/bin/python benchmarks/report.py --experiment paired --budget xlong
name: paired
budgets_file: budgets.yaml
seeds: [0, 1, 2]
variants:
  - {name: skill_critic, task: diagonal_maze, algo: skill_critic, set: {warmup_checkpoint: true}}
  - {name: spirl, task: diagonal_maze, algo: spirl, fork_from: skill_critic}
  # Diagnostic of the alpha_z cause (BENCHMARKS.md, "Results: paired"): the same pair with the HL's target
  # divergence delta_z = 10 nats from step 0 (default 1, the reference's maze value). Before the first reward
  # alpha_z collapses and the HL finds the route far from the skill prior (KL_z 4-50); dual descent back to
  # delta_z = 1 then takes the route away. Here both methods may stay 10 nats from the prior, warm-up included.
  #   .venv/bin/python benchmarks/experiments.py run paired --budget xlong --variants skill_critic_dz10 spirl_dz10
  - {name: skill_critic_dz10, task: diagonal_maze, algo: skill_critic, set: {warmup_checkpoint: true, delta_z: 10.0}}
  - {name: spirl_dz10, task: diagonal_maze, algo: spirl, fork_from: skill_critic_dz10, set: {delta_z: 10.0}}
