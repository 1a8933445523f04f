# Experiment "clip": the critic-overestimation lead of issue 6's cause hunt (BENCHMARKS.md, "Results:
# fork"). In the long-budget runs the HL critic values the states of episodes that all failed at 100-3,500
# (seed 2: above the 1,000 that H = 10 steps of reward 1 per step can reach at gamma_z = 0.99), and
# Skill-Critic's LL, whose eq. Qat target is that Q^z, drifts towards it. Here every Bellman target is
# clipped at the largest achievable return (max_step_reward: 1, the maze's reward; a diagnostic, not the
# paper), for SPiRL and for Skill-Critic with the fork-after-success warm-up of warmup.yaml (300k). The two
# share their warm-up bit for bit; the Skill-Critic run keeps its warm-up checkpoint for forks.
#
#   .venv/bin/python benchmarks/experiments.py run clip --budget long --workers 2
#   .venv/bin/python benchmarks/report.py --experiment clip --budget long
name: clip
budgets_file: budgets.yaml
seeds: [0, 1, 2]
variants:
  - {name: spirl_clip, task: diagonal_maze, algo: spirl, set: {max_step_reward: 1.0}}
  - {name: skill_critic_warmup300k_clip, task: diagonal_maze, algo: skill_critic,
     set: {hl_warmup_steps: 300000, max_step_reward: 1.0, warmup_checkpoint: true}}
