"""Print ll_q.md: per run, the mean Q^a / KL_a / alpha_a / Q^z logged in the 25k steps up to fixed steps.

    python3 benchmarks/results/paired-xlong-ll-inputs/ll_q.py > benchmarks/results/paired-xlong-ll-inputs/ll_q.md
    python3 benchmarks/results/paired-xlong-ll-inputs/ll_q.py RESULTS_DIR SEED [SEED ...] > RESULTS_DIR/ll_q.md

RESULTS_DIR (default: this folder, seeds 2 and 3) holds ``runs/diagonal_maze/skill_critic_{refobs,refall}_s<seed>``.
"""
import csv
import sys
from pathlib import Path

STEPS = (550_000, 600_000, 750_000, 1_000_000)
LABELS = (("`skill_critic_refobs`: LL reads everything", "skill_critic_refobs_s{}"),
          ("`skill_critic_refall`: LL as the reference", "skill_critic_refall_s{}"))
HERE = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent
SEEDS = sys.argv[2:] if len(sys.argv) > 2 else ["2", "3"]
RUNS = tuple((seed, label, run.format(seed)) for seed in SEEDS for label, run in LABELS)


def mean(rows, col, step):
    v = [float(r[col]) for r in rows if r.get(col) not in ("", None) and step - 25_000 < float(r["step"]) <= step]
    return sum(v) / len(v) if v else None


def num(x):
    return "-" if x is None else (f"{x:,.1f}" if abs(x) < 100 else f"{x:,.0f}")


print("Mean of the values logged in the 25k steps up to the step named, per run: Q^a / KL_a (to the action "
      "prior) / alpha_a / Q^z. Both runs of a seed continue the same 500k warm-up (`skill_critic_refobs`'s).\n")
print("| seed | run | " + " | ".join(f"{s // 1000}k: Q^a / KL_a / alpha_a / Q^z" for s in STEPS) + " |")
print("|---|---|" + "---|" * len(STEPS))
for seed, label, run in RUNS:
    with open(HERE / "runs" / "diagonal_maze" / run / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    cells = []
    for s in STEPS:
        q, kl, alpha, qz = (mean(rows, c, s) for c in ("ll/q", "ll/kl", "ll/alpha", "hl/q"))
        cells.append(f"{num(q)} / {num(kl)} / {'-' if alpha is None else f'{alpha:.2g}'} / {num(qz)}")
    print(f"| {seed} | {label} | " + " | ".join(cells) + " |")
