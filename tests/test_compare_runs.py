"""benchmarks/compare_runs.py: equal runs are reported identical, any changed value or tensor is found."""
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks import compare_runs  # noqa: E402

HEADER = "step,wall_time,rate/env_steps_per_s,schedule/warmup,hl/q,eval/return\n"


def _run(d: Path, rows: list[str], learner: dict | None = None) -> Path:
    d.mkdir(parents=True)
    (d / "metrics.csv").write_text(HEADER + "".join(r + "\n" for r in rows))
    if learner is not None:
        torch.save({"learner": learner}, d / "checkpoint.pt")
    return d


def _learner(q: float) -> dict:
    return {"config": {"run_dir": "x"}, "hl": {"critic": {"w": torch.tensor([1.0, q])}}, "env_steps": 10}


def test_identical_runs_pass_and_machine_columns_are_ignored(tmp_path, capsys):
    a = _run(tmp_path / "a", ["1000,5.0,300.0,1.0,0.25,", "2000,9.0,310.0,1.0,0.5,12.0"], _learner(2.0))
    b = _run(tmp_path / "b", ["1000,7.5,200.0,0.0,0.25,", "2000,15.0,190.0,0.0,0.5,12.0"], _learner(2.0))
    assert compare_runs.main([str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert "| metrics.csv values | 3 | 3 | 0 |" in out and "| learner tensors in checkpoint.pt | 1 | 1 | 0 |" in out


def test_a_changed_value_or_tensor_is_reported(tmp_path, capsys):
    a = _run(tmp_path / "a", ["1000,5.0,300.0,1.0,0.25,", "2000,9.0,310.0,1.0,0.5,12.0"], _learner(2.0))
    b = _run(tmp_path / "b", ["1000,5.0,300.0,1.0,0.25,", "2000,9.0,310.0,1.0,0.50000001,12.0"], _learner(2.0))
    c = _run(tmp_path / "c", ["1000,5.0,300.0,1.0,0.25,", "2000,9.0,310.0,1.0,0.5,12.0"], _learner(2.0000002))
    assert compare_runs.main([str(a), str(b)]) == 1
    assert "step 2000 hl/q: 0.5 != 0.50000001" in capsys.readouterr().out
    assert compare_runs.main([str(a), str(c)]) == 1
    assert "hl.critic.w" in capsys.readouterr().out
    # up to a step, or with a column prefix, only that part counts
    assert compare_runs.main([str(a), str(b), "--metrics-only", "--until-step", "1000"]) == 0
    assert compare_runs.main([str(a), str(b), "--metrics-only", "--prefix", "eval/"]) == 0


def test_missing_inputs_are_a_clear_error(tmp_path, capsys):
    a = _run(tmp_path / "a", ["1000,5.0,300.0,1.0,0.25,"])
    assert compare_runs.main([str(a), str(tmp_path / "nope")]) == 2
    assert "has no metrics.csv" in capsys.readouterr().err
    b = _run(tmp_path / "b", ["1000,5.0,300.0,1.0,0.25,"])
    assert compare_runs.main([str(a), str(b)]) == 2
    assert "--metrics-only" in capsys.readouterr().err
    assert compare_runs.main([str(a), str(b), "--metrics-only"]) == 0
