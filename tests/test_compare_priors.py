"""benchmarks/compare_priors.py: the table and the plot from eval_skills --task reports."""
import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks import compare_priors  # noqa: E402


def _report(path: Path, first_steps: list[int], route_steps: list[int], task: str = "diagonal_maze") -> Path:
    n = len(first_steps)
    reached = [f for f in first_steps if f >= 0]
    pol = {
        "episodes_at_goal": len(reached), "mean_return": 1.5, "closest_goal_distance_median": 6.8,
        "first_goal_step_median": float(sorted(reached)[len(reached) // 2]) if reached else None,
        "first_goal_step_per_episode": first_steps, "closest_route_steps_per_episode": route_steps,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"task": task, "episode_seeds": list(range(n)),
                                "rollouts": {p: pol for p in ("prior", "unit", "random")}}))
    return path


def test_wilson_interval_matches_known_values():
    assert compare_priors.wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    lo, hi = compare_priors.wilson_interval(6, 1000)
    assert lo == pytest.approx(0.00276, abs=1e-4) and hi == pytest.approx(0.01301, abs=1e-4)


def test_table_counts_goal_episodes_and_route_progress(tmp_path, capsys):
    a = _report(tmp_path / "a" / "eval.json", [-1, 1300, -1, -1], [0, 0, 15, 35])
    b = _report(tmp_path / "b" / "eval.json", [-1, -1, -1, -1], [25, 25, 25, 40])
    png = tmp_path / "progress.png"
    assert compare_priors.main([str(a), str(b), "--labels", "5k", "85k", "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    # build 5k: 1 of 4 at the goal; within 30 / 20 / 10 grid steps: 3, 3 and 2 of the 4
    assert "| 5k | prior | 4 | 1 (25.00%;" in out and "| 75.00% | 75.00% | 50.00% |" in out
    assert "| 85k | prior | 4 | 0 (0.00%;" in out and "| 75.00% | 0.00% | 0.00% |" in out
    assert png.stat().st_size > 1000


def test_a_random_maze_report_or_two_tasks_are_refused(tmp_path, capsys):
    a = _report(tmp_path / "a" / "eval.json", [-1], [3])
    other = _report(tmp_path / "c" / "eval.json", [-1], [3], task="curvy_tunnel")
    assert compare_priors.main([str(a), str(other)]) == 2
    assert "different tasks" in capsys.readouterr().err
    rm = tmp_path / "rm" / "eval.json"
    rm.parent.mkdir()
    rm.write_text(json.dumps({"task": "random_maze", "layout_seeds": [1], "rollouts": {}}))
    assert compare_priors.main([str(rm)]) == 2
    assert "not an eval_skills --task report" in capsys.readouterr().err
