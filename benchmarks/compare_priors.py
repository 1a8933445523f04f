"""Compare Stage 1 builds by their prior rollouts on one Stage 2 task (issue 6: does the skill prior reach
the goal from the task's start, and how far along the route does it get?).

    .venv/bin/python -m skill_critic_ros.tools.eval_skills --checkpoint A/skills.pt --task diagonal_maze \\
        --episodes 2000 --out OUT_A --set reconstruction=false          # the same for build B
    .venv/bin/python benchmarks/compare_priors.py OUT_A/eval.json OUT_B/eval.json --labels A B \\
        --plot progress_builds.png

Reads ``eval_skills --task`` reports (``eval.json``) and prints one markdown row per build and policy:
episodes at the goal with a 95 % Wilson interval, the return, the first step at the goal, the closest
distance to the goal, and the share of episodes that came within 10 / 20 / 30 grid steps of the goal.
``--plot`` draws the share of episodes within d grid steps of the goal against d for every build's
prior (and N(0, I) skills, dashed), the curve of ``progress.png`` for several builds in one figure.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

POLICIES = ("prior", "unit", "random")
WITHIN = (30, 20, 10)


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion k / n."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def load_report(path: Path) -> dict:
    report = json.loads(Path(path).read_text())
    if report.get("task", "random_maze") == "random_maze" or "episode_seeds" not in report:
        raise ValueError(f"{path}: not an eval_skills --task report (task = {report.get('task')!r})")
    for p in POLICIES:
        if "closest_route_steps_per_episode" not in report["rollouts"].get(p, {}):
            raise ValueError(f"{path}: policy {p!r} has no closest_route_steps_per_episode (an older report)")
    return report


def rows(reports: dict[str, dict]) -> list[str]:
    """The markdown table: one row per build and policy."""
    head = ("| build | policy | episodes | at the goal (95 % CI) | return | first step at the goal (median) | "
            "closest to the goal (median) | " + " | ".join(f"within {d} grid steps" for d in WITHIN) + " |")
    out = [head, "|" + "---|" * (7 + len(WITHIN))]
    for label, rep in reports.items():
        for p in POLICIES:
            s = rep["rollouts"][p]
            n = len(s["first_goal_step_per_episode"])
            k = s["episodes_at_goal"]
            lo, hi = wilson_interval(k, n)
            first = "-" if s["first_goal_step_median"] is None else f"{s['first_goal_step_median']:.0f}"
            steps = np.asarray(s["closest_route_steps_per_episode"])
            within = " | ".join(f"{(steps <= d).mean():.2%}" for d in WITHIN)
            out.append(f"| {label} | {p} | {n} | {k} ({k / n:.2%}; {lo:.2%}-{hi:.2%}) | {s['mean_return']:.2f} | "
                       f"{first} | {s['closest_goal_distance_median']:.2f} m | {within} |")
    return out


def plot(reports: dict[str, dict], path: Path) -> Path:
    """The progress curves of every build's prior (solid) and N(0, I) skills (dashed), one colour per build."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sim_bridge.registry import make_env
    from skill_critic_ros.tools.eval_skills import plot_progress, start_route_steps

    task = next(iter(reports.values()))["task"]
    env = make_env(task)
    start = start_route_steps(env.layout)
    env.close()
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    curves, styles = {}, {}
    for i, (label, rep) in enumerate(reports.items()):
        for p, linestyle in (("prior", "-"), ("unit", "--")):
            s = rep["rollouts"][p]
            steps = s["closest_route_steps_per_episode"]
            key = f"{label}: {p} ({s['episodes_at_goal']}/{len(steps)} at the goal)"
            curves[key] = steps
            styles[key] = {"linestyle": linestyle, "color": colours[i % len(colours)]}
    return Path(plot_progress(path, curves, start, f"{task}: skill-prior rollouts from the start, by Stage 1 build",
                              styles))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("reports", nargs="+", type=Path, help="eval.json files of eval_skills --task")
    ap.add_argument("--labels", nargs="+", help="one name per report (default: its directory name)")
    ap.add_argument("--plot", type=Path, help="write the progress curves of all builds to this PNG")
    args = ap.parse_args(argv)
    labels = args.labels or [p.parent.name for p in args.reports]
    if len(labels) != len(args.reports):
        ap.error(f"{len(args.reports)} reports but {len(labels)} labels")
    try:
        reports = {lab: load_report(p) for lab, p in zip(labels, args.reports)}
    except (OSError, ValueError) as e:
        print(f"compare_priors: {e}", file=sys.stderr)
        return 2
    tasks = {r["task"] for r in reports.values()}
    if len(tasks) != 1:
        print(f"compare_priors: the reports are of different tasks {sorted(tasks)}", file=sys.stderr)
        return 2
    print("\n".join(rows(reports)))
    if args.plot:
        print(f"wrote {plot(reports, args.plot)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
