# Experiment "main" (paper Sec. IV-A, Fig. 3/4): all five algorithms on both maze tasks, every seed
# fine-tuning from ONE shared Stage 1 checkpoint (runs/experiments/stage1/<budget>/).
#
#   .venv/bin/python benchmarks/experiments.py run main --budget pilot --workers 2
#   .venv/bin/python benchmarks/report.py --experiment main --budget pilot
#
# Budgets: see budgets.yaml (shared with the ablations so that both compare at the same scale).
name: main
budgets_file: budgets.yaml
seeds: [0, 1, 2]
grid:                                   # every task x every algorithm; the variant is named after the algo
  tasks: [diagonal_maze, curvy_tunnel]
  algos: [skill_critic, spirl, reskill, sac, bc_sac]
